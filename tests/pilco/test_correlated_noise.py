"""A measurement error that lasts (an AR(1) navigation error) in the policy's input, carried by the rollout."""

from __future__ import annotations

import numpy as np
import pytest

from hil.pilco.errors import ConfigError
from hil.pilco.optimise import loop_arrays, predict_trajectory
from hil.pilco.policy import RBFPolicy
from hil.pilco.policy_file import NumpyPolicy, augment
from hil.pilco.posterior import predict_np
from hil.pilco.propagate import RolloutSpec

from .conftest import angle_loop_model, assert_return_gradient

U_MAX = np.array([1.5])
# x = [x0, x1 (an angle)]; z = [x0, x1, sin x1, cos x1]; the policy and the model see [x0, sin x1, cos x1].
NOISE = ((0, 0.04, 0.8), (1, 0.03, 0.6))
CORRELATED = RolloutSpec(state_dim=2, action_dim=1, horizon=8, angle_indices=(1,), correlated_noise=NOISE)
WHITE = np.array([0.01, 0.0])


def _policy(seed: int = 31) -> tuple[RBFPolicy, dict]:
    policy = RBFPolicy(input_dim=3, action_dim=1, n_centres=4)
    rng = np.random.default_rng(seed)
    params = policy.init_params(rng, np.zeros(3), np.eye(3))
    params["targets"] = 2.0 * rng.standard_normal((4, 1))
    return policy, params


def _arrays(spec: RolloutSpec, m0: np.ndarray, s0: np.ndarray, obs_noise: np.ndarray | None = None):
    w = np.zeros((spec.z_dim, spec.z_dim))
    w[0, 0] = 1.0
    return loop_arrays(spec, U_MAX, m0, s0, np.zeros(spec.z_dim), w, obs_noise=obs_noise)


def test_the_rollout_matches_monte_carlo_of_the_loop_with_a_lasting_error() -> None:
    """The state and action moments of a loop whose policy sees x + n + e, n an AR(1) error on both
    states (one an angle) and e white, against sampling that loop."""
    post = angle_loop_model()
    policy, params = _policy()
    m0, s0 = np.array([0.2, 0.5]), np.diag([0.02, 0.01])
    traj = predict_trajectory(policy, params, post, CORRELATED, _arrays(CORRELATED, m0, s0, WHITE))
    rng = np.random.default_rng(32)
    n_samples = 200_000
    var, corr = np.array([e[1] for e in NOISE]), np.array([e[2] for e in NOISE])
    x = rng.multivariate_normal(m0, s0, size=n_samples)
    n = rng.standard_normal((n_samples, 2)) * np.sqrt(var)
    act = NumpyPolicy("rbf", 2, 1, (1,), CORRELATED.policy_index, U_MAX, policy.export(params))
    for t in range(5):
        seen = x + n + rng.standard_normal((n_samples, 2)) * np.sqrt(WHITE)
        u = act(seen)
        np.testing.assert_allclose(traj["action_mean"][t], u.mean(0), atol=0.1 * u.std())
        mean, v = predict_np(post, np.hstack([augment(x, (1,))[:, [0, 2, 3]], u]))
        x = x + mean + np.sqrt(np.maximum(v, 0)) * rng.standard_normal(mean.shape)
        n = corr * n + np.sqrt((1 - corr**2) * var) * rng.standard_normal((n_samples, 2))
        # moment matching is exact per stage but approximate over the loop (non-Gaussian x_t)
        sd = x.std(0)
        np.testing.assert_allclose(traj["state_mean"][t], x.mean(0), atol=0.05 * sd.max())
        np.testing.assert_allclose(traj["state_cov"][t], np.cov(x.T), atol=0.1 * sd.max() ** 2)


def test_the_correlation_reaches_the_state_it_spreads() -> None:
    """The same variance lasting spreads the loop more than white, and by about what sampling says;
    with no correlation it is the white noise of that variance to rounding."""
    post = angle_loop_model()
    policy, params = _policy()
    m0, s0 = np.array([0.2, 0.5]), np.diag([0.02, 0.01])
    lasting = RolloutSpec(state_dim=2, action_dim=1, horizon=8, angle_indices=(1,), correlated_noise=((0, 0.09, 0.9),))
    memoryless = RolloutSpec(state_dim=2, action_dim=1, horizon=8, angle_indices=(1,), correlated_noise=((0, 0.09, 0.0),))
    plain = RolloutSpec(state_dim=2, action_dim=1, horizon=8, angle_indices=(1,))
    slow = predict_trajectory(policy, params, post, lasting, _arrays(lasting, m0, s0))
    fast = predict_trajectory(policy, params, post, memoryless, _arrays(memoryless, m0, s0))
    white = predict_trajectory(policy, params, post, plain, _arrays(plain, m0, s0, np.array([0.09, 0.0])))
    for key in ("state_mean", "state_cov", "action_mean", "action_cov", "cost_mean"):
        np.testing.assert_allclose(fast[key], white[key], rtol=1e-9, atol=1e-12)
    assert slow["state_cov"][-1][0, 0] > 1.2 * white["state_cov"][-1][0, 0]


def test_the_return_has_a_finite_gradient_through_the_lasting_error() -> None:
    post = angle_loop_model()
    policy, params = _policy()
    assert_return_gradient(policy, params, post, CORRELATED, _arrays(CORRELATED, np.array([0.4, 0.5]), np.diag([0.05, 0.1]), WHITE))


@pytest.mark.parametrize("noise, message", [
    (((2, 0.01, 0.5),), "must be in"),
    (((0, -0.01, 0.5),), "variance"),
    (((0, 0.01, 1.0),), "correlation"),
    (((0, 0.01),), "state, variance, correlation"),
    (((0, 0.01, 0.5), (0, 0.02, 0.5)), "one entry per state"),
])
def test_bad_correlated_noise_is_refused(noise: tuple, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        RolloutSpec(state_dim=2, action_dim=1, horizon=2, angle_indices=(1,), correlated_noise=noise)
