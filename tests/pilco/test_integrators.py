"""Integrator states: an exact linear step beside the learned model (a policy's integral action)."""

from __future__ import annotations

import numpy as np
import pytest

from hil.pilco.dataset import Dataset
from hil.pilco.errors import ConfigError
from hil.pilco.optimise import loop_arrays, predict_trajectory
from hil.pilco.policy import RBFPolicy
from hil.pilco.policy_file import NumpyPolicy, augment
from hil.pilco.posterior import predict_np
from hil.pilco.propagate import RolloutSpec

from .conftest import angle_loop_model, assert_return_gradient

U_MAX = np.array([1.5])
DT, DECAY = 0.2, 0.9
# x = [x0, x1 (an angle), i] with i' = DECAY i + DT x0; z = [x0, x1, i, sin x1, cos x1]. The model sees
# [x0, sin x1, cos x1, u] (the default leaves the raw angle and the integrator out); the policy also i
# (the default).
INTEGRATED = RolloutSpec(state_dim=3, action_dim=1, horizon=6, angle_indices=(1,), integrators=((2, 0, DT, DECAY),))
PLAIN = RolloutSpec(state_dim=2, action_dim=1, horizon=6, angle_indices=(1,))




def _policy(input_dim: int, seed: int = 31) -> tuple[RBFPolicy, dict]:
    policy = RBFPolicy(input_dim=input_dim, action_dim=1, n_centres=4)
    rng = np.random.default_rng(seed)
    params = policy.init_params(rng, np.zeros(input_dim), np.eye(input_dim))
    params["targets"] = rng.standard_normal((4, 1))
    return policy, params


def _arrays(spec: RolloutSpec, m0: np.ndarray, s0: np.ndarray):
    w = np.zeros((spec.z_dim, spec.z_dim))
    w[0, 0] = 1.0
    target = np.zeros(spec.z_dim)
    return loop_arrays(spec, U_MAX, m0, s0, target, w)


def test_the_integrator_step_matches_monte_carlo_when_the_policy_acts_on_it() -> None:
    post = angle_loop_model()
    policy, params = _policy(4)
    m0, s0 = np.array([0.2, 0.5, 0.3]), np.diag([0.05, 0.02, 0.02])
    traj = predict_trajectory(policy, params, post, INTEGRATED, _arrays(INTEGRATED, m0, s0))
    rng = np.random.default_rng(32)
    x = rng.multivariate_normal(m0, s0, size=100_000)
    act = NumpyPolicy("rbf", 3, 1, (1,), INTEGRATED.policy_index, U_MAX, policy.export(params))
    for t in range(4):
        u = act(x)
        mean, var = predict_np(post, np.hstack([augment(x[:, :2], (1,))[:, [0, 2, 3]], u]))
        i_next = DECAY * x[:, 2] + DT * x[:, 0]
        x = np.c_[x[:, :2] + mean + np.sqrt(np.maximum(var, 0)) * rng.standard_normal(mean.shape), i_next]
        # moment matching is exact per stage but approximate over the loop (non-Gaussian x_t)
        sd = x.std(0)
        np.testing.assert_allclose(traj["state_mean"][t], x.mean(0), atol=0.05 * sd.max())
        np.testing.assert_allclose(traj["state_cov"][t], np.cov(x.T), atol=0.1 * sd.max() ** 2)
    # the integrator's first step is exact whatever the loop: i' = DECAY i + DT x0 of the Gaussian start
    var = DECAY**2 * s0[2, 2] + 2 * DECAY * DT * s0[0, 2] + DT**2 * s0[0, 0]
    assert traj["state_cov"][0][2, 2] == pytest.approx(var, rel=1e-12)
    # and its mean at every step: E[i'] = DECAY E[i] + DT E[x0]
    means = np.vstack([m0, traj["state_mean"]])
    np.testing.assert_allclose(means[1:, 2], DECAY * means[:-1, 2] + DT * means[:-1, 0], rtol=1e-12, atol=1e-14)
    for cov in traj["state_cov"]:
        assert np.linalg.eigvalsh(cov).min() > -1e-12


def test_an_integrator_the_policy_ignores_leaves_the_modelled_states_as_they_were() -> None:
    """The model does not see the integrator: without integral action the loop is the plain one."""
    post = angle_loop_model()
    policy, params = _policy(3)
    spec = RolloutSpec(state_dim=3, action_dim=1, horizon=6, angle_indices=(1,), policy_inputs=(0, 3, 4),
                       integrators=((2, 0, DT, 1.0),))
    m0, s0 = np.array([0.4, 0.5, 0.0]), np.diag([0.05, 0.1, 1e-3])
    with_i = predict_trajectory(policy, params, post, spec, _arrays(spec, m0, s0))
    plain = predict_trajectory(policy, params, post, PLAIN, _arrays(PLAIN, m0[:2], s0[:2, :2]))
    np.testing.assert_allclose(with_i["state_mean"][:, :2], plain["state_mean"], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(with_i["state_cov"][:, :2, :2], plain["state_cov"], rtol=1e-10, atol=1e-12)
    # a pure integrator's mean is the running sum of its source's means
    sums = DT * np.cumsum(np.r_[m0[0], plain["state_mean"][:-1, 0]])
    np.testing.assert_allclose(with_i["state_mean"][:, 2], sums, rtol=1e-10, atol=1e-12)


def test_the_return_has_a_finite_gradient_through_the_integrator() -> None:
    post = angle_loop_model()
    policy, params = _policy(4)
    arr = _arrays(INTEGRATED, np.array([0.4, 0.5, 0.3]), np.diag([0.05, 0.1, 0.02]))
    assert_return_gradient(policy, params, post, INTEGRATED, arr)


@pytest.mark.parametrize("kwargs, message", [
    ({"integrators": ((1, 0, DT, 1.0),)}, "not an angle"),
    ({"integrators": ((2, 2, DT, 1.0),)}, "distinct"),
    ({"integrators": ((2, 0, DT, 0.0),)}, "decay"),
    ({"integrators": ((2, 0, DT),)}, "state, source, gain, decay"),
    ({"integrators": ((2, 0, DT, 1.0),), "dynamics_inputs": (0, 2, 3, 4)}, "their step is known"),
])
def test_bad_integrators_are_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        RolloutSpec(state_dim=3, action_dim=1, horizon=2, angle_indices=(1,), **kwargs)


def test_the_model_learns_only_the_states_it_does_not_know() -> None:
    data = Dataset(3, 1)
    x = np.arange(12.0).reshape(4, 3)
    data.add_episode(x, np.ones((3, 1)))
    _, y = data.model_data((1,), INTEGRATED.dynamics_index, INTEGRATED.model_outputs)
    assert INTEGRATED.model_outputs == (0, 1) and INTEGRATED.dynamics_index == (0, 3, 4)
    assert INTEGRATED.policy_index == (0, 2, 3, 4), "the policy acts on its integrator"
    np.testing.assert_array_equal(y, np.full((3, 2), 3.0))
    # all outputs named: the very targets of no outputs named, in the same (C) order, so that a
    # model without integrators fits to the same last bit
    _, every = data.model_data((1,), outputs=(0, 1, 2))
    _, plain = data.model_data((1,))
    assert every.flags["C_CONTIGUOUS"] and np.array_equal(every, plain)
