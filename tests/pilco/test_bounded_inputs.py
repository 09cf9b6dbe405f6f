"""Bounded policy inputs: ``b sin(clip(p / b, -pi/2, pi/2))``, moment-matched, and the same map in flight."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from hil.pilco._jax import jnp
from hil.pilco.errors import ConfigError, PolicyFileFormatError
from hil.pilco.moments import bounded_moments
from hil.pilco.optimise import loop_arrays, predict_trajectory
from hil.pilco.policy import LinearPolicy
from hil.pilco.policy_file import (
    NumpyPolicy,
    augment,
    bound_inputs,
    content_hash,
    load_policy,
    save_policy,
)
from hil.pilco.posterior import predict_np
from hil.pilco.propagate import RolloutSpec

from .conftest import angle_loop_model, check_moments_mc

U_MAX = np.array([1.5])


def test_bounded_moments_match_monte_carlo_inside_and_beyond_the_clip() -> None:
    rng = np.random.default_rng(41)
    m = np.array([0.3, 1.4, -0.2])
    a = rng.standard_normal((3, 3))
    s = a @ a.T / 3 + 0.2 * np.eye(3)
    bounds = (0.0, 0.6, 1.0)  # input 1's mean is past its clip (0.94), input 2's sd spans it
    mean, cov, g = (np.asarray(v) for v in bounded_moments(jnp.asarray(m), jnp.asarray(s), bounds))
    x = rng.multivariate_normal(m, s, size=200_000)
    check_moments_mc(x, m, bound_inputs(x, bounds), mean, cov, g, s, "bounded inputs")
    assert mean[0] == m[0] and cov[0, 0] == s[0, 0]  # an unbounded input passes as it is
    assert np.abs(mean[1]) < 0.6 and np.linalg.eigvalsh(cov).min() > 0.0


def test_no_bound_is_the_identity() -> None:
    m, s = jnp.asarray([0.1, 0.2]), jnp.eye(2)
    assert bounded_moments(m, s, ()) == (m, s, None)
    assert bounded_moments(m, s, (0.0, 0.0))[2] is None


def _loop(bounds: tuple[float, ...]) -> tuple[RolloutSpec, LinearPolicy, dict]:
    spec = RolloutSpec(state_dim=2, action_dim=1, horizon=5, angle_indices=(1,), policy_bounds=bounds)
    policy = LinearPolicy(input_dim=3, action_dim=1, squash="sin_clip")
    return spec, policy, {"weights": np.array([[1.2, 0.4, -0.3]]), "bias": np.array([0.1])}


def _arrays(spec: RolloutSpec, m0: np.ndarray, s0: np.ndarray):  # type: ignore[no-untyped-def]
    w = np.zeros((spec.z_dim, spec.z_dim))
    w[0, 0] = 1.0
    return loop_arrays(spec, U_MAX, m0, s0, np.zeros(spec.z_dim), w)


def test_a_closed_loop_with_a_bounded_input_matches_monte_carlo() -> None:
    post = angle_loop_model()
    m0, s0 = np.array([0.8, 0.4]), np.diag([0.09, 0.03])
    spec, policy, params = _loop((0.5, 0.0, 0.0))
    traj = predict_trajectory(policy, params, post, spec, _arrays(spec, m0, s0))
    act = NumpyPolicy("linear", 2, 1, (1,), spec.policy_index, U_MAX, policy.export(params), squash="sin_clip",
                      input_bounds=spec.policy_bounds)
    rng = np.random.default_rng(42)
    x0 = x = rng.multivariate_normal(m0, s0, size=100_000)
    for t in range(4):
        u = act(x)
        if t == 0:  # the action's moments at the Gaussian start: one moment-matched stage each
            assert traj["action_mean"][0] == pytest.approx(u.mean(), abs=0.01 * U_MAX[0])
            # the squash sees a clipped, not Gaussian, input: its variance is moment-matched, not exact
            assert traj["action_cov"][0][0, 0] == pytest.approx(u.var(), rel=0.1)
        mean, var = predict_np(post, np.hstack([augment(x, (1,))[:, [0, 2, 3]], u]))
        x = x + mean + np.sqrt(np.maximum(var, 0)) * rng.standard_normal(mean.shape)
        sd = x.std(0)
        np.testing.assert_allclose(traj["state_mean"][t], x.mean(0), atol=0.05 * sd.max())
        np.testing.assert_allclose(traj["state_cov"][t], np.cov(x.T), atol=0.1 * sd.max() ** 2)
    # the bound is what the loop sees: without it the same gains act on x0 = 0.8 in full, and the
    # first action's mean would be another (checked on samples: a second rollout costs a compile)
    free = dataclasses.replace(act, input_bounds=())
    assert abs(free(x0).mean() - traj["action_mean"][0]) > 0.3


def test_policy_bounds_must_match_the_policy_inputs() -> None:
    with pytest.raises(ConfigError, match="policy_bounds"):
        RolloutSpec(state_dim=2, action_dim=1, horizon=5, angle_indices=(1,), policy_bounds=(0.3,))
    with pytest.raises(ConfigError, match="policy_bounds"):
        RolloutSpec(state_dim=2, action_dim=1, horizon=5, angle_indices=(1,), policy_bounds=(-1.0, 0.0, 0.0))


def _linear(bounds: tuple[float, ...]) -> NumpyPolicy:
    return NumpyPolicy("linear", 2, 1, (), (0, 1), U_MAX, {"weights": np.array([[2.0, -1.0]]), "bias": np.array([0.1])},
                       squash="sin_clip", input_bounds=bounds)


def test_a_saved_policy_keeps_its_bounds_and_flies_them(tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    save_policy(path, _linear((0.5, 0.0)))
    back = load_policy(path)
    assert back.input_bounds == (0.5, 0.0)
    assert json.loads(path.read_text())["version"] == 2, "a version-1 reader must refuse what it would misfly"
    # 3 m of input 0 acts as 0.5 (the bound), input 1 in full
    assert back.unsquashed(np.array([3.0, 0.2]))[0] == pytest.approx(2.0 * 0.5 - 0.2 + 0.1)
    assert back.unsquashed(np.array([0.01, 0.2]))[0] == pytest.approx(2.0 * 0.5 * np.sin(0.02) - 0.2 + 0.1)
    save_policy(path, _linear(()))
    assert "input_bounds" not in path.read_text() and load_policy(path).input_bounds == ()
    assert json.loads(path.read_text())["version"] == 1


def test_bounds_and_version_go_together(tmp_path: Path) -> None:
    doc = _linear((0.5, 0.0)).to_dict()
    doc["version"] = 1
    doc["sha256"] = content_hash(doc)
    path = tmp_path / "p.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(PolicyFileFormatError, match="may not hold input_bounds"):
        load_policy(path)


def test_bad_bounds_are_a_format_error() -> None:
    with pytest.raises(PolicyFileFormatError, match="input_bounds"):
        _linear((0.5,))
    with pytest.raises(PolicyFileFormatError, match="input_bounds"):
        _linear((0.5, float("nan")))
