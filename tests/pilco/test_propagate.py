"""Closed-loop propagation: deterministic limit, Monte Carlo comparison, gradients vs finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from hil.pilco._jax import jnp
from hil.pilco.errors import ConfigError, NonFiniteError, NotPositiveDefiniteError
from hil.pilco.gp import GPHyperparameters, full_posterior
from hil.pilco.moments import gp_moments_jit
from hil.pilco.optimise import (
    evaluate_policy,
    loop_arrays,
    optimise_policy,
    predict_trajectory,
)
from hil.pilco.policy import RBFPolicy
from hil.pilco.policy_file import NumpyPolicy, augment
from hil.pilco.posterior import pad_posterior, predict_np
from hil.pilco.propagate import RolloutSpec

from .conftest import angle_loop_model, assert_return_gradient

# a 2-state system whose second state is an angle: z = [x0, x1, sin x1, cos x1], policy and model
# see [x0, sin x1, cos x1]; one action
SPEC = RolloutSpec(state_dim=2, action_dim=1, horizon=6, angle_indices=(1,))
U_MAX = np.array([1.5])
POLICY = RBFPolicy(input_dim=3, action_dim=1, n_centres=4)




def _params(seed: int = 31) -> dict:
    rng = np.random.default_rng(seed)
    p = POLICY.init_params(rng, np.zeros(3), np.eye(3))
    p["targets"] = rng.standard_normal((4, 1))
    return p


def _arrays(s0: np.ndarray, spec: RolloutSpec = SPEC):
    w = np.diag([1.0, 0.0, 0.5, 0.5])
    return loop_arrays(spec, U_MAX, np.array([0.2, 0.5]), s0, augment(np.array([0.0, np.pi]), (1,)), w)


def _numpy_policy(params: dict) -> NumpyPolicy:
    return NumpyPolicy("rbf", 2, 1, (1,), SPEC.policy_inputs, U_MAX, POLICY.export(params))


def test_small_variance_equals_deterministic_step() -> None:
    """From an (almost) known state the first step is exact: action, mean and the GP variance."""
    post, params = angle_loop_model(), _params()
    traj = predict_trajectory(POLICY, params, post, SPEC, _arrays(1e-12 * np.eye(2)))
    x = np.array([0.2, 0.5])
    u = _numpy_policy(params)(x)
    np.testing.assert_allclose(traj["action_mean"][0], u, atol=1e-9)
    mean, var = predict_np(post, np.hstack([augment(x, (1,))[[0, 2, 3]], u])[None])
    np.testing.assert_allclose(traj["state_mean"][0], x + mean[0], atol=1e-9)
    np.testing.assert_allclose(np.diag(traj["state_cov"][0]), var[0], rtol=1e-5, atol=1e-12)


def test_propagation_close_to_monte_carlo() -> None:
    post, params = angle_loop_model(), _params()
    s0 = np.diag([0.05, 0.1])
    traj = predict_trajectory(POLICY, params, post, SPEC, _arrays(s0))
    rng = np.random.default_rng(32)
    n = 100_000
    x = rng.multivariate_normal([0.2, 0.5], s0, size=n)
    pol = _numpy_policy(params)
    for t in range(3):
        u = pol(x)
        mean, var = predict_np(post, np.hstack([augment(x, (1,))[:, [0, 2, 3]], u]))
        x = x + mean + np.sqrt(np.maximum(var, 0)) * rng.standard_normal(mean.shape)
        # moment matching is exact per stage but approximate over the loop (non-Gaussian x_t):
        # means within 5 % of the spread, covariances within 10 %
        sd = x.std(0)
        np.testing.assert_allclose(traj["state_mean"][t], x.mean(0), atol=0.05 * sd.max())
        np.testing.assert_allclose(traj["state_cov"][t], np.cov(x.T), atol=0.1 * sd.max() ** 2)


def test_return_gradient_matches_finite_differences() -> None:
    post, params = angle_loop_model(), _params()
    assert_return_gradient(POLICY, params, post, SPEC, _arrays(np.diag([0.05, 0.1])), directions=3)


def test_padding_does_not_change_the_moments() -> None:
    post = angle_loop_model()
    m, s = jnp.asarray([0.1, 0.9, 0.4, 0.3]), jnp.asarray(np.diag([0.05, 0.02, 0.02, 0.1]))
    plain = gp_moments_jit(post, m, s)
    padded = gp_moments_jit(pad_posterior(post, 32), m, s)
    for a, b in zip(plain, padded, strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-12, atol=1e-14)


def test_optimiser_reduces_the_expected_return() -> None:
    post = angle_loop_model()
    arr = _arrays(np.diag([0.05, 0.1]))
    res = optimise_policy(POLICY, _params(34), post, SPEC, arr, maxiter=8)
    assert res.value < res.initial_value and res.n_rejected == 0 and res.n_evals >= 8
    v, _ = evaluate_policy(POLICY, res.params, post, SPEC, arr)
    assert v == pytest.approx(res.value)
    quick = optimise_policy(POLICY, _params(34), post, SPEC, arr, maxiter=50, time_budget=0.0)
    assert quick.n_evals < res.n_evals  # stopped after the first iteration


def test_a_time_budget_bounds_the_search_not_the_compile() -> None:
    """The first optimisation of a new shape compiles for longer than its budget, then still runs the
    iterations the budget buys: the compile is the process's one-off, reported apart."""
    spec = RolloutSpec(state_dim=2, action_dim=1, horizon=13, angle_indices=(1,))  # a shape no other test compiles
    post, arr = angle_loop_model(), _arrays(np.diag([0.05, 0.1]), spec)
    budget = 0.3
    res = optimise_policy(POLICY, _params(34), post, spec, arr, maxiter=12, time_budget=budget)
    assert res.compile_seconds > budget, "a fresh program takes longer to compile than this budget"
    assert res.n_evals >= 12 and res.seconds > res.compile_seconds
    again = optimise_policy(POLICY, _params(34), post, spec, arr, maxiter=12, time_budget=budget)
    assert again.compile_seconds == 0.0 and again.n_evals == res.n_evals, "the same search, nothing compiled"


def test_bad_matrices_raise_specific_errors() -> None:
    post, params = angle_loop_model(), _params()
    with pytest.raises(NotPositiveDefiniteError, match="initial state covariance"):
        _arrays(np.array([[1.0, 2.0], [2.0, 1.0]]))
    broken = post._replace(inv_k=np.asarray(post.inv_k).copy())
    broken.inv_k[0, 0, 0] = np.nan  # an injected corrupt model matrix
    with pytest.raises(NonFiniteError, match="expected return"):
        evaluate_policy(POLICY, params, broken, SPEC, _arrays(np.diag([0.05, 0.1])))
    with pytest.raises(ConfigError, match="dynamics model"):
        evaluate_policy(
            POLICY,
            params,
            post._replace(lengthscales=np.ones((3, 4)), signal_var=np.ones(3)),
            SPEC,
            _arrays(np.diag([0.05, 0.1])),
        )


def test_state_limit_penalty_is_the_tail_mass_and_steers_the_optimiser() -> None:
    """The penalty adds w * P(x outside its box) per step: checked against the Gaussian tails, its
    gradient against finite differences, and optimising with it lowers the predicted tail mass."""
    from scipy.stats import norm

    post, params = angle_loop_model(), _params()
    s0 = np.diag([0.05, 0.1])
    w = np.diag([1.0, 0.0, 0.5, 0.5])
    args = (SPEC, U_MAX, np.array([0.2, 0.5]), s0, augment(np.array([0.0, np.pi]), (1,)), w)
    limits = ((0, -np.inf, 0.25),)  # one-sided: x0 must stay below 0.25
    plain, penalised = loop_arrays(*args), loop_arrays(*args, state_limits=limits, limit_weight=3.0)
    traj = predict_trajectory(POLICY, params, post, SPEC, penalised)
    tail = norm.sf((0.25 - traj["state_mean"][:, 0]) / np.sqrt(traj["state_cov"][:, 0, 0]))
    np.testing.assert_allclose(traj["limit_probability"], tail, rtol=1e-9, atol=1e-12)
    v0, _ = evaluate_policy(POLICY, params, post, SPEC, plain)
    v1, g = evaluate_policy(POLICY, params, post, SPEC, penalised, with_grad=True)
    assert tail.sum() > 0.05, "the test needs a limit the rollout actually reaches"
    assert v1 == pytest.approx(v0 + 3.0 * tail.sum(), rel=1e-9)
    flat = POLICY.flatten(params)
    rng = np.random.default_rng(5)
    for k in rng.choice(len(flat), 3, replace=False):
        e = np.zeros_like(flat)
        e[k] = 1e-6
        vp, _ = evaluate_policy(POLICY, POLICY.unflatten(flat + e), post, SPEC, penalised)
        vm, _ = evaluate_policy(POLICY, POLICY.unflatten(flat - e), post, SPEC, penalised)
        assert g[k] == pytest.approx((vp - vm) / 2e-6, rel=1e-4, abs=1e-7)
    free = optimise_policy(POLICY, params, post, SPEC, plain, maxiter=30)
    held = optimise_policy(POLICY, params, post, SPEC, penalised, maxiter=30)
    p_free = predict_trajectory(POLICY, free.params, post, SPEC, penalised)["limit_probability"].sum()
    p_held = predict_trajectory(POLICY, held.params, post, SPEC, penalised)["limit_probability"].sum()
    assert p_held < p_free, (p_held, p_free)
    with pytest.raises(ConfigError, match="state limit"):
        loop_arrays(*args, state_limits=((5, 0.0, 1.0),), limit_weight=1.0)


def test_the_policy_acts_on_a_noisy_measurement() -> None:
    """With measurement noise the first action's moments are those of the policy at x0 + e (Monte
    Carlo, exact for a linear policy on a known state); the noise enters the action, never the state
    itself, and a negative or NaN variance is refused."""
    from hil.pilco.policy import LinearPolicy

    spec = RolloutSpec(state_dim=2, action_dim=1, horizon=3)
    policy = LinearPolicy(input_dim=2, action_dim=1)
    params = {"weights": np.array([[2.0, -3.0]]), "bias": np.array([0.3])}
    rng = np.random.default_rng(40)
    x = rng.standard_normal((25, 2))
    u = rng.uniform(-1.5, 1.5, (25, 1))
    hyp = GPHyperparameters(np.full((2, 3), 1.5), np.array([0.1, 0.1]), np.array([1e-4, 1e-4]))
    post = full_posterior(hyp, np.hstack([x, u]), np.c_[0.1 * x[:, 0] + 0.2 * u[:, 0], -0.1 * u[:, 0]])
    x0, noise = np.array([0.2, 0.1]), np.array([0.1**2, 0.05**2])
    args = (spec, U_MAX, x0, 1e-12 * np.eye(2), np.zeros(2), np.eye(2))
    clean = predict_trajectory(policy, params, post, spec, loop_arrays(*args))
    noisy = predict_trajectory(policy, params, post, spec, loop_arrays(*args, obs_noise=noise))
    e = rng.standard_normal((400_000, 2)) * np.sqrt(noise)
    a = U_MAX[0] * np.sin((x0 + e) @ params["weights"][0] + params["bias"][0])
    assert noisy["action_mean"][0, 0] == pytest.approx(a.mean(), abs=3e-3)
    assert noisy["action_cov"][0, 0, 0] == pytest.approx(a.var(), rel=1e-2)
    assert clean["action_cov"][0, 0, 0] < 1e-9 < 0.1 * noisy["action_cov"][0, 0, 0]
    # the state itself is not measured: its first spread comes only from the model and the action
    assert noisy["state_cov"][0, 0, 0] > clean["state_cov"][0, 0, 0]
    for bad in (np.array([-1.0, 0.0]), np.array([np.nan, 0.0]), np.zeros(3)):
        with pytest.raises(ConfigError, match="obs_noise"):
            loop_arrays(*args, obs_noise=bad)


def test_the_prediction_is_the_optimisers_own_rollout() -> None:
    """The predicted trajectory comes from the program the optimiser evaluates: its summed cost is
    the expected return to the last bit, for a policy the optimiser moved as well as a drawn one
    (two programs round differently, and near an indefinite covariance one turns NaN)."""
    post = angle_loop_model()
    arr = _arrays(0.05 * np.eye(2))
    moved = optimise_policy(POLICY, _params(), post, SPEC, arr, maxiter=5).params
    for params in (_params(), _params(7), moved):
        value, _ = evaluate_policy(POLICY, params, post, SPEC, arr)
        traj = predict_trajectory(POLICY, params, post, SPEC, arr)
        assert np.sum(traj["cost_mean"]) == value


def test_the_first_starts_cost_counts_from_cost_from() -> None:
    """``cost_from``: the first start's return sums the expected cost from that step on, the limit
    penalty at every step; a further start counts every step; the gradient holds; the plateau's
    largest return counts the same steps; a window outside the horizon is refused."""
    from hil.pilco.search import on_plateau

    post, params = angle_loop_model(), _params()
    s0 = np.diag([0.05, 0.1])
    w = np.diag([1.0, 0.0, 0.5, 0.5])
    late = RolloutSpec(state_dim=2, action_dim=1, horizon=6, angle_indices=(1,), cost_from=4)
    args = (U_MAX, np.array([0.2, 0.5]), s0, augment(np.array([0.0, np.pi]), (1,)), w)
    limits = {"state_limits": ((0, -np.inf, 0.25),), "limit_weight": 3.0}
    traj = predict_trajectory(POLICY, params, post, SPEC, loop_arrays(SPEC, *args, **limits))
    cost, tail = traj["cost_mean"], traj["limit_probability"]
    assert tail.sum() > 0.05 and cost[:4].sum() > 0.1, "the test needs a cost and a penalty before step 5"
    v_all, _ = evaluate_policy(POLICY, params, post, SPEC, loop_arrays(SPEC, *args, **limits))
    v_late, _ = evaluate_policy(POLICY, params, post, late, loop_arrays(late, *args, **limits))
    assert v_all == pytest.approx(cost.sum() + 3.0 * tail.sum(), rel=1e-9)
    assert v_late == pytest.approx(cost[4:].sum() + 3.0 * tail.sum(), rel=1e-9)
    np.testing.assert_allclose(predict_trajectory(POLICY, params, post, late, loop_arrays(late, *args))["cost_mean"], cost,
                               rtol=1e-12, err_msg="the window changes what is counted, not the prediction")
    # a further start at the first one's mean and covariance: its whole return enters the mean
    both = loop_arrays(late, *args, extra_starts=((np.array([0.2, 0.5]), s0),))
    v_both, _ = evaluate_policy(POLICY, params, post, late, both)
    assert v_both == pytest.approx(0.5 * (cost[4:].sum() + cost.sum()), rel=1e-9)
    assert_return_gradient(POLICY, params, post, late, both)
    largest = (2 + 6) / 2  # two counted steps from the first start, six from the further one
    assert on_plateau(0.51 * largest, late, 0.5, extra_starts=1) and not on_plateau(0.49 * largest, late, 0.5, extra_starts=1)
    for bad in (-1, 6):
        with pytest.raises(ConfigError, match="cost_from"):
            RolloutSpec(state_dim=2, action_dim=1, horizon=6, angle_indices=(1,), cost_from=bad)
