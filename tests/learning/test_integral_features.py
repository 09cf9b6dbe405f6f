"""``int.<error>`` features: the controller integrates in flight what the dataset recomputes, and
PILCO steps them exactly instead of learning them."""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np
import pytest

from hil.commands.compose import make_link
from hil.episode.session import run_dive
from hil.learning.controllers import ExploreController
from hil.learning.dataset import episode_data, transitions
from hil.learning.spec import LearningSpecError, integral_columns, learning_spec
from hil.learning.train import pilco_config
from hil.logs import read_episode
from hil.navigation.ekf import NavNoise
from hil.safety.config import load_envelope, tightened_by
from hil.scenario import Recipe, load_scenario

EXTRA = ("q", "r", "lag.propeller_rpm", "z", "int.e_z")


@pytest.fixture(scope="module")
def spec():  # type: ignore[no-untyped-def]
    sc = load_scenario("depth")
    return learning_spec(sc, tightened_by(load_envelope(), sc.envelope), extra_state=EXTRA)


@pytest.fixture(scope="module")
def dive(tmp_path_factory, spec) -> Path:  # type: ignore[no-untyped-def]
    sc = spec.scenario
    path = tmp_path_factory.mktemp("dives") / "integral.mcap"
    asyncio.run(run_dive(make_link("sil:", scenario=sc, seed=6), ExploreController(spec, seed=6),
                         tightened_by(load_envelope(), sc.envelope), rate_hz=sc.control_rate_hz, duration_s=8.0,
                         log_path=path, metadata={}, nav_noise=NavNoise.uniform(sc.noise_variance)))
    return path


def test_the_integral_is_an_integrator_state_of_its_error(spec) -> None:  # type: ignore[no-untyped-def]
    j, i = spec.state_names.index("int.e_z"), spec.state_names.index("e_z")
    assert spec.integrators == ((j, i, spec.dt_s, 1.0),)
    rollout = pilco_config(spec, np.zeros(spec.state_dim), np.eye(spec.state_dim), Recipe(), seed=0).spec()
    assert j not in rollout.model_outputs, "the model does not learn what is known"
    assert j not in rollout.dynamics_index, "nor does the vehicle's motion depend on it"
    assert j in rollout.policy_index, "the policy acts on it"
    with pytest.raises(LearningSpecError, match="int.e_chi"):
        learning_spec(spec.scenario, load_envelope(), extra_state=("q", "int.e_chi"))


def test_the_controller_integrates_what_the_dataset_recomputes(dive: Path, spec) -> None:  # type: ignore[no-untyped-def]
    j, i = spec.state_names.index("int.e_z"), spec.state_names.index("e_z")
    online = np.asarray(read_episode(dive).controller_internals["x.int.e_z"], float)
    raw = episode_data(dive, spec, smooth=False)
    assert len(online) == 40 and online[0] == 0.0 and online[-1] > 1.0, "a dive from the surface accumulates depth error"
    np.testing.assert_allclose(integral_columns(raw.states, spec)["int.e_z"], online, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(raw.states[:, j], online, rtol=1e-12, atol=1e-12)
    # the model's data is smoothed; its integral is recomputed from the smoothed error, so that each
    # transition takes exactly the step the rollout takes
    x0, _, x1 = transitions(episode_data(dive, spec), spec)
    np.testing.assert_allclose(x1[:, j], x0[:, j] + spec.dt_s * x0[:, i], rtol=1e-12, atol=1e-12)
    assert np.max(np.abs(x0[:, j] - online[:-1])) < 0.05 * np.ptp(online), "smoothing moves the integral little"
