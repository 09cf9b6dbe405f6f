"""A baseline's dive gives the model the features a policy would have seen on it, not the baseline's own."""

from __future__ import annotations

import asyncio
import copy
from pathlib import Path

import numpy as np
import pytest

from firmware_iface.angles import wrap_angle
from hil.commands.compose import make_link
from hil.episode.session import run_dive
from hil.learning.controllers import FeatureController
from hil.learning.dataset import episode_data
from hil.learning.spec import learning_spec
from hil.logs import read_episode
from hil.navigation.ekf import NavNoise
from hil.navstate import NavState
from hil.safety.config import load_envelope, tightened_by
from hil.scenario import ScenarioError, load_scenario, scenario_data, scenario_from_dict


def test_policy_los_gains_default_to_the_course_and_leave_the_pid_alone() -> None:
    data, source = scenario_data("path")
    partial = copy.deepcopy(data)
    partial["los"]["policy"] = {"delta_z_m": 5.0}
    sc = scenario_from_dict(partial, source)
    own, pid = sc.make_guidance(for_policy=True).gains, sc.make_guidance().gains
    assert own.delta_z_m == 5.0 and pid.delta_z_m == 150.0
    assert (own.delta_y_m, own.k_x, own.k_y, own.steering) == (pid.delta_y_m, pid.k_x, pid.k_y, pid.steering)
    del partial["los"]["policy"]
    bare = scenario_from_dict(partial, source)
    assert bare.make_guidance(for_policy=True).gains == bare.make_guidance().gains
    for bad, message in (({"k_x": -1.0}, r"\[los.policy\]\.k_x: must be >= 0"),
                         ({"k_q": 1.0}, r"\[los.policy\]: unknown key\(s\) k_q")):
        partial["los"]["policy"] = bad
        with pytest.raises(ScenarioError, match=message):
            scenario_from_dict(partial, source)


@pytest.mark.parametrize("name, differs", [("depth", "e_theta"), ("path", "e_chi")])
def test_a_baseline_dive_gives_the_features_the_policy_would_have_seen(name: str, differs: str, tmp_path: Path) -> None:
    """The depth PID's ``e_theta`` is against its depth loop's pitch demand and the path PID's LOS
    has its own gains (the shipped ``[los.policy]``): the model must still learn the policy's errors from their dives."""
    sc = load_scenario(name)
    env = tightened_by(load_envelope(), sc.envelope)
    spec = learning_spec(sc, env)
    path = tmp_path / "pid.mcap"
    asyncio.run(run_dive(make_link("sil:", scenario=sc, seed=5), sc.make_controller("pid"), env,
                         rate_hz=sc.control_rate_hz, duration_s=20.0, log_path=path, metadata={"phase": "test"},
                         nav_noise=NavNoise.uniform(sc.noise_variance)))
    log = read_episode(path)
    data = episode_data(path, spec, smooth=False)
    n = len(data.states)
    assert n >= 90, data.note

    seen = FeatureController(spec, phase="test")  # what a policy flying this dive would have seen
    nav = log.telemetry_filtered
    at = {float(t): i for i, t in enumerate(nav["t_s"])}
    rows = [at[float(t)] for t in log.controller_internals["t_s"][:n]]
    expected = np.array([seen.features(float(nav["t_s"][i]), NavState(*(float(nav[k][i]) for k in NavState.FIELDS)))
                         for i in rows])
    errors = [i for i, s in enumerate(spec.state_names) if s in sc.task.guidance_states]
    np.testing.assert_allclose(data.states[:, errors], expected[:, errors], rtol=0, atol=1e-12)

    j = spec.state_names.index(differs)
    own = np.asarray(log.controller_internals[differs], float)[:n]
    assert np.max(np.abs(wrap_angle(data.states[:, j] - own))) > 0.02, f"the PID's own {differs} is another quantity"
