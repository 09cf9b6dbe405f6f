"""RBF/linear policy moments (before and after the squash) and the saturating cost, against Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest

from hil.pilco._jax import jax, jnp
from hil.pilco.cost import SaturatingCost, saturating_cost_moments
from hil.pilco.errors import ConfigError
from hil.pilco.policy import LinearPolicy, RBFPolicy, action_moments
from hil.pilco.policy_file import NumpyPolicy

from .conftest import check_moments_mc, mc_close, random_spd

N_MC = 200_000


def _rbf(seed: int = 0) -> tuple[RBFPolicy, dict]:
    pol = RBFPolicy(input_dim=3, action_dim=2, n_centres=6)
    rng = np.random.default_rng(seed)
    params = pol.init_params(rng, np.zeros(3), np.eye(3))
    params["targets"] = rng.standard_normal((6, 2))  # larger than the 0.1 init, so outputs matter
    return pol, params


def _numpy(pol: RBFPolicy | LinearPolicy, params: dict, u_max: np.ndarray) -> NumpyPolicy:
    kind = "rbf" if isinstance(pol, RBFPolicy) else "linear"
    return NumpyPolicy(kind, pol.input_dim, pol.action_dim, (), tuple(range(pol.input_dim)), u_max, pol.export(params))


def test_rbf_policy_moments_match_monte_carlo() -> None:
    pol, params = _rbf()
    rng = np.random.default_rng(5)
    m, s = np.array([0.2, -0.3, 0.5]), random_spd(rng, 3, 0.6)
    jp = {k: jnp.asarray(v) for k, v in params.items()}
    mean, cov, c = (np.asarray(a) for a in jax.jit(pol.moments)(jp, jnp.asarray(m), jnp.asarray(s)))
    x = rng.multivariate_normal(m, s, size=N_MC)
    f = _numpy(pol, params, np.ones(2)).unsquashed(x)
    check_moments_mc(x, m, f, mean, cov, c, s, "RBF policy")


def test_squashed_rbf_actions_match_monte_carlo() -> None:
    pol, params = _rbf(1)
    u_max = np.array([3.0, 0.5])
    rng = np.random.default_rng(6)
    m, s = np.array([0.0, 0.4, -0.2]), random_spd(rng, 3, 0.4)
    jp = {k: jnp.asarray(v) for k, v in params.items()}
    mean, cov, c = (
        np.asarray(a)
        for a in jax.jit(action_moments, static_argnums=0)(pol, jp, jnp.asarray(m), jnp.asarray(s), jnp.asarray(u_max))
    )
    x = rng.multivariate_normal(m, s, size=N_MC)
    u = _numpy(pol, params, u_max)(x)
    # PILCO squashes a Gaussian fitted to the (non-Gaussian) RBF output, so the composition is an
    # approximation (each stage is exact, see the tests above): compare to within 5 % of the action
    # scale, not to the MC error (measured here: 0.3 % of the mean scale, 2.8 % of the variance; the chained
    # input-output covariance is off by up to 35 % in one entry, so it is checked per stage only)
    np.testing.assert_allclose(mean, u.mean(0), atol=0.05 * u.std(0).max())
    np.testing.assert_allclose(cov, np.cov(u.T), atol=0.05 * np.cov(u.T).max())
    assert np.all(np.abs(u) <= u_max + 1e-12)


def test_linear_policy_squashed_exact() -> None:
    pol = LinearPolicy(2, 2)
    params = {"weights": np.array([[1.0, -0.5], [0.3, 0.8]]), "bias": np.array([0.2, -0.1])}
    u_max = np.array([1.5, 4.0])
    rng = np.random.default_rng(7)
    m, s = np.array([0.3, -0.6]), random_spd(rng, 2, 0.5)
    mean, cov, c = (
        np.asarray(a) for a in action_moments(pol, params, jnp.asarray(m), jnp.asarray(s), jnp.asarray(u_max))
    )
    x = rng.multivariate_normal(m, s, size=N_MC)
    check_moments_mc(x, m, _numpy(pol, params, u_max)(x), mean, cov, c, s, "linear + gSin")


def test_saturating_cost_mean_and_variance_match_monte_carlo() -> None:
    rng = np.random.default_rng(8)
    target = np.array([0.5, -0.2, 1.0])
    a = rng.standard_normal((2, 3))
    w = a.T @ a / 0.3  # rank 2: PSD but singular, as with a tip-distance cost
    cost = SaturatingCost(target, w)
    m, s = np.array([0.2, 0.1, 0.7]), random_spd(rng, 3, 0.4)
    mean, var = (
        float(v)
        for v in jax.jit(saturating_cost_moments)(jnp.asarray(m), jnp.asarray(s), jnp.asarray(target), jnp.asarray(w))
    )
    c = cost(rng.multivariate_normal(m, s, size=N_MC))
    mc_close(c, np.array(mean), "cost mean")
    mc_close((c - mean) ** 2, np.array(var), "cost variance")
    assert 0.0 < mean < 1.0 and var > 0.0


def test_a_scale_mixture_of_costs_matches_monte_carlo_and_one_width_is_the_plain_cost() -> None:
    """The mixture's mean and variance (the cross terms between widths included) against samples;
    the one-width mixture is exactly the plain cost; the narrow term still has a slope where the
    wide one is flat."""
    rng = np.random.default_rng(9)
    target, w = np.zeros(2), np.diag([1.0, 4.0])
    mixture = SaturatingCost(target, w, (1.0, 0.1))
    m, s = np.array([0.05, -0.02]), random_spd(rng, 2, 0.03)
    moments = jax.jit(saturating_cost_moments)
    mean, var = (float(v) for v in moments(jnp.asarray(m), jnp.asarray(s), jnp.asarray(target),
                                            jnp.asarray(mixture.weight_stack)))
    c = mixture(rng.multivariate_normal(m, s, size=N_MC))
    mc_close(c, np.array(mean), "mixture mean")
    mc_close((c - mean) ** 2, np.array(var), "mixture variance")
    plain = [float(v) for v in moments(jnp.asarray(m), jnp.asarray(s), jnp.asarray(target), jnp.asarray(w))]
    single = [float(v) for v in moments(jnp.asarray(m), jnp.asarray(s), jnp.asarray(target),
                                        jnp.asarray(SaturatingCost(target, w).weight_stack))]
    assert single == plain
    slope = jax.grad(lambda x, ws: moments(x, jnp.asarray(s) * 0.0, jnp.asarray(target), ws)[0])
    wide, both = (float(jnp.linalg.norm(slope(jnp.asarray(m), jnp.asarray(ws))))
                  for ws in (w[None], mixture.weight_stack))
    assert both > 10.0 * wide, "near the target the narrow width gives the slope"
    with pytest.raises(ConfigError, match="widths"):
        SaturatingCost(target, w, (1.0, 0.0))


def test_a_width_per_dimension_narrows_only_the_errors_it_names() -> None:
    """A width of one factor per dimension divides W_ij by w_i w_j: its term is the plain cost of
    the rescaled weights, against samples too; equal factors are the scalar width."""
    rng = np.random.default_rng(10)
    target, w = np.zeros(3), np.array([[1.0, 0.3, 0.0], [0.3, 2.0, 0.0], [0.0, 0.0, 0.5]])
    per_dim = SaturatingCost(target, w, (1.0, (1.0, 1.0, 0.1)))
    scale = np.array([1.0, 1.0, 0.1])
    np.testing.assert_allclose(per_dim.weight_stack[1], w / np.outer(scale, scale), rtol=1e-15)
    np.testing.assert_array_equal(SaturatingCost(target, w, ((0.1, 0.1, 0.1),)).weight_stack,
                                  SaturatingCost(target, w, (0.1,)).weight_stack)
    z = np.array([[0.1, -0.1, 0.2]])
    assert per_dim(z)[0] > SaturatingCost(target, w)(z)[0], "the narrow dimension's error costs more"
    assert per_dim(np.array([[0.1, -0.1, 0.0]]))[0] == pytest.approx(SaturatingCost(target, w)(np.array([[0.1, -0.1, 0.0]]))[0]), \
        "an error only in the other dimensions costs as in the plain cost"
    m, s = np.array([0.05, -0.02, 0.1]), random_spd(rng, 3, 0.03)
    mean, var = (float(v) for v in jax.jit(saturating_cost_moments)(
        jnp.asarray(m), jnp.asarray(s), jnp.asarray(target), jnp.asarray(per_dim.weight_stack)))
    c = per_dim(rng.multivariate_normal(m, s, size=N_MC))
    mc_close(c, np.array(mean), "per-dimension mixture mean")
    mc_close((c - mean) ** 2, np.array(var), "per-dimension mixture variance")
    for bad in ((1.0, (1.0, 0.1)), ((1.0, 1.0, -0.1),)):
        with pytest.raises(ConfigError, match="widths"):
            SaturatingCost(target, w, bad)
