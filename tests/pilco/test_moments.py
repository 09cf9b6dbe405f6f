"""Moment matching against Monte Carlo (>= 1e5 samples): GP, squashing, trig augmentation."""

from __future__ import annotations

import numpy as np
import pytest

from hil.pilco._jax import jax, jnp
from hil.pilco.moments import (
    augment_moments,
    clipped_sin_moments,
    gp_moments_jit,
    sat_moments,
    sin_moments,
    squash_moments,
    trig_moments,
)
from hil.pilco.posterior import predict_np

from .conftest import check_moments_mc, random_spd

N_MC = 200_000


def _np(*arrs: object) -> list[np.ndarray]:
    return [np.asarray(a) for a in arrs]


@pytest.mark.parametrize("linear_mean", [False, True])
def test_gp_moments_match_monte_carlo(toy_posterior, linear_mean: bool) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(0)
    post = toy_posterior
    if linear_mean:  # f = A x + b + g: the trend's mean, its covariance with g and its slope join
        post = post._replace(mean_weights=np.array([[0.7, -1.2, 0.4], [0.0, 0.9, -2.0]]), mean_bias=np.array([0.3, -0.5]))
    m = np.array([0.3, -0.2, 0.1])
    s = random_spd(rng, 3, 0.5)
    mean, cov, c = _np(*gp_moments_jit(post, jnp.asarray(m), jnp.asarray(s)))
    x = rng.multivariate_normal(m, s, size=N_MC)
    mu, var = predict_np(post, x)
    check_moments_mc(x, m, mu, mean, cov, c, s, "GP", extra_var=var)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    if linear_mean:
        plain = _np(*gp_moments_jit(toy_posterior, jnp.asarray(m), jnp.asarray(s)))[0]
        np.testing.assert_allclose(mean - plain, post.mean_weights @ m + post.mean_bias, atol=1e-12)


def test_gp_moments_at_deterministic_input_equal_prediction(toy_posterior) -> None:
    m = np.array([0.1, 0.4, -0.3])
    mean, cov, _ = _np(*gp_moments_jit(toy_posterior, jnp.asarray(m), jnp.zeros((3, 3))))
    mu, var = predict_np(toy_posterior, m[None])
    np.testing.assert_allclose(mean, mu[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.diag(cov), var[0], rtol=1e-6, atol=1e-10)


@pytest.mark.parametrize(
    ("moments", "squash", "name"),
    [(squash_moments, lambda x: np.sin(x), "gSin"), (sat_moments, lambda x: (9 * np.sin(x) + np.sin(3 * x)) / 8, "gSat"),
     (clipped_sin_moments, lambda x: np.sin(np.clip(x, -np.pi / 2, np.pi / 2)), "clipped sine")],
)
def test_squash_moments_match_monte_carlo(moments, squash, name) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(1)
    m = np.array([0.5, -1.2, 2.0])
    s = random_spd(rng, 3, 0.8)
    u_max = np.array([2.0, 0.5, 10.0])
    mean, cov, c = _np(*jax.jit(moments)(jnp.asarray(m), jnp.asarray(s), jnp.asarray(u_max)))
    x = rng.multivariate_normal(m, s, size=N_MC)
    check_moments_mc(x, m, u_max * squash(x), mean, cov, c, s, name)


def test_trig_moments_match_monte_carlo() -> None:
    rng = np.random.default_rng(2)
    m = np.array([0.2, 2.5, -0.7, 1.0])
    s = random_spd(rng, 4, 0.6)
    ang = (1, 3)
    mean, cov, c = _np(*jax.jit(trig_moments, static_argnums=2)(jnp.asarray(m), jnp.asarray(s), ang))
    x = rng.multivariate_normal(m, s, size=N_MC)
    f = np.hstack([np.sin(x[:, ang]), np.cos(x[:, ang])])
    check_moments_mc(x, m, f, mean, cov, c, s, "gTrig")


def test_augment_joint_is_consistent() -> None:
    rng = np.random.default_rng(3)
    m, s = np.array([0.1, 1.0]), random_spd(rng, 2, 0.4)
    mz, sz = _np(*jax.jit(augment_moments, static_argnums=2)(jnp.asarray(m), jnp.asarray(s), (1,)))
    x = rng.multivariate_normal(m, s, size=N_MC)
    z = np.hstack([x, np.sin(x[:, [1]]), np.cos(x[:, [1]])])
    from .conftest import mc_close

    mc_close(z, mz, "augmented mean")
    dz = z - mz
    mc_close(dz[:, :, None] * dz[:, None, :], sz, "augmented covariance")
    assert np.linalg.eigvalsh(sz)[0] > -1e-12


def test_sin_moments_with_repeated_index_and_phase() -> None:
    rng = np.random.default_rng(4)
    m, s = np.array([0.7, -0.4]), random_spd(rng, 2, 0.7)
    idx, phase, amp = np.array([0, 0, 1]), np.array([0.0, 0.3, -1.0]), np.array([1.0, 2.0, 0.5])
    mean, cov, c = _np(
        *jax.jit(sin_moments, static_argnums=2)(
            jnp.asarray(m), jnp.asarray(s), tuple(idx), jnp.asarray(phase), jnp.asarray(amp)
        )
    )
    x = rng.multivariate_normal(m, s, size=N_MC)
    check_moments_mc(x, m, amp * np.sin(x[:, idx] + phase), mean, cov, c, s, "sin")


def test_clipped_sine_holds_its_peak_where_the_sine_turns_back() -> None:
    """Far past +pi/2 the sine's mean falls back towards 0 while the clipped one stays at full action;
    near zero, with a small spread, the two agree; a zero spread is exact, not NaN."""
    u_max = jnp.ones(2)
    s = jnp.diag(jnp.array([0.05, 0.05]) ** 2)
    far = jnp.array([2.8, -2.8])
    clip_far, sine_far = clipped_sin_moments(far, s, u_max)[0], squash_moments(far, s, u_max)[0]
    np.testing.assert_allclose(clip_far, [1.0, -1.0], atol=1e-9)
    assert np.all(np.abs(np.asarray(sine_far)) < 0.4)
    near = jnp.array([0.3, -0.2])
    for a, b in zip(clipped_sin_moments(near, s, u_max), squash_moments(near, s, u_max)):
        np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-9)
    mean, cov, c = clipped_sin_moments(near, jnp.zeros((2, 2)), u_max)
    np.testing.assert_allclose(mean, np.sin([0.3, -0.2]), rtol=1e-9)
    assert np.all(np.isfinite(np.asarray(cov))) and np.all(np.isfinite(np.asarray(c)))


@pytest.mark.parametrize("s", [np.array([[22.0, 3.0], [3.0, 4.0]]),  # sd 4.7 and 2 rad
                               np.array([[4.0, 3.996], [3.996, 4.0]])],  # correlation 0.999
                         ids=["wide", "wide-and-correlated"])
def test_clipped_sine_moments_stay_consistent_when_the_input_is_wide(s: np.ndarray) -> None:
    """Pre-squash sd of several rad (a steep gain on a wide state, as in a depth rollout): the
    moments still match Monte Carlo, and the joint covariance of input and output stays positive
    semi-definite (with few quadrature nodes inside the clip window it went indefinite, and the
    next rollout step was NaN); also where the two inputs are all but perfectly correlated, where
    the pair's expansion converges slowest."""
    rng = np.random.default_rng(5)
    m = np.array([1.4, -3.0])
    u_max = np.array([1.0, 0.5])
    mean, cov, c = _np(*jax.jit(clipped_sin_moments)(jnp.asarray(m), jnp.asarray(s), jnp.asarray(u_max)))
    x = rng.multivariate_normal(m, s, size=N_MC)
    check_moments_mc(x, m, u_max * np.sin(np.clip(x, -np.pi / 2, np.pi / 2)), mean, cov, c, s, "wide clipped sine")
    cross = s @ c
    joint = np.block([[s, cross], [cross.T, cov]])
    assert np.linalg.eigvalsh(joint)[0] > -1e-9
