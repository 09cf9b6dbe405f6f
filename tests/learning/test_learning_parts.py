"""The AUV side of learning: actions, features from real dives, datasets, run state, risk."""

from __future__ import annotations

import asyncio
import dataclasses
import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from firmware_iface.angles import wrap_angle
from hil.cli import main
from hil.commands.compose import make_link
from hil.episode.session import run_dive
from hil.learning.controllers import ExploreController, PerturbedBaselineController
from hil.learning.dataset import (
    episode_data,
    measurement_noise,
    run_dataset,
    smooth_features,
    training_data,
    transitions,
)
from hil.learning.runstate import RunDirError, RunState, warm_start_iteration
from hil.learning.settings import CampaignSettings
from hil.learning.spec import (
    BreachLimit,
    LearningSpecError,
    learning_spec,
    saturating_cost,
)
from hil.learning.train import breach_probability, initial_distribution, pilco_config
from hil.logs import read_episode
from hil.navigation.ekf import NavNoise
from hil.pilco import PilcoLearner
from hil.pilco.errors import ConfigError
from hil.safety.config import load_envelope, tightened_by
from hil.scenario import Recipe, ScenarioError, load_scenario


@pytest.fixture(scope="module")
def spec():  # type: ignore[no-untyped-def]
    """The waypoint problem with a fixed added state, so that these tests do not follow the shipped file."""
    sc = load_scenario("waypoint")
    return learning_spec(sc, tightened_by(load_envelope(), sc.envelope), extra_state=("q", "r", "prev.propeller_rpm"))


@pytest.fixture(scope="module")
def explore_log(tmp_path_factory, spec) -> Path:  # type: ignore[no-untyped-def]
    path = tmp_path_factory.mktemp("dives") / "explore.mcap"
    sc = spec.scenario
    link = make_link("sil:", scenario=sc, seed=3)
    env = tightened_by(load_envelope(), sc.envelope)
    asyncio.run(run_dive(link, ExploreController(spec, seed=3), env, rate_hz=sc.control_rate_hz,
                         duration_s=sc.training.duration_s, log_path=path, metadata={},
                         nav_noise=NavNoise.uniform(sc.noise_variance)))
    return path


def test_action_map_round_trip(spec) -> None:  # type: ignore[no-untyped-def]
    a = np.array([[-1.0, 0.0, 1.0], [0.5, -0.5, 0.25]])
    cmds = [spec.actions.to_command(row) for row in a]
    assert cmds[0].propeller_rpm == 0.0 and cmds[0].elevator_rad == 0.0
    assert cmds[0].rudder_rad == pytest.approx(spec.actions.high[2])
    cols = {n: np.array([getattr(c, n) for c in cmds]) for n in spec.actions.names}
    assert np.allclose(spec.actions.from_columns(cols), a)
    assert spec.actions.to_command(np.array([5.0, -5.0, 0.0])).propeller_rpm == 3000.0, "clipped to the range"


def test_shipped_specs_add_rates_propeller_speed_and_surface_with_zero_cost() -> None:
    sc = load_scenario("waypoint")
    shipped = learning_spec(sc, load_envelope())
    assert shipped.state_names == ("e_psi", "e_theta", "e_u", "q", "r", "lag.propeller_rpm", "z")
    assert shipped.cost_weights[3:] == (0.0,) * 4
    assert shipped.policy_inputs == (0, 1, 2, 3, 4, 5), "z is for the dynamics model only"
    depth = learning_spec(load_scenario("depth"), load_envelope())
    assert depth.state_names[4:] == ("q", "r", "lag.propeller_rpm", "z") and depth.policy_inputs == (0, 1, 2, 3, 4, 5, 6)
    path = learning_spec(load_scenario("path"), load_envelope())
    assert path.state_names[3:] == ("q", "r", "lag.propeller_rpm") and path.policy_inputs is None, "the default extra state"


def test_spec_adds_rates_with_zero_cost(spec) -> None:  # type: ignore[no-untyped-def]
    assert spec.state_names == ("e_psi", "e_theta", "e_u", "q", "r", "prev.propeller_rpm")
    assert spec.cost_weights[3:] == (0.0, 0.0, 0.0)
    assert spec.horizon == 60 and spec.dt_s == pytest.approx(0.2), "12 s at 5 Hz"
    assert max(abs(v) for v in spec.actions.high[1:]) <= load_envelope().max_fin_rad + 1e-12


def test_dataset_from_a_real_dive_matches_the_log(explore_log: Path, spec) -> None:  # type: ignore[no-untyped-def]
    data = episode_data(explore_log, spec)
    assert data.states.shape == (60, 6) and data.actions.shape == (60, 3)
    # The previous-action feature is the action the envelope applied one tick before.
    assert np.allclose(data.states[1:, 5], data.actions[:-1, 0], atol=1e-9)
    assert data.states[0, 5] == -1.0, "the disarmed vehicle's propeller was off"
    assert data.transitions == 59 and not data.recovered
    assert np.all(np.abs(data.actions) <= 1.0)
    assert data.actions[:, 0].std() > 0.05, "random actuation varies"
    x0, u0, x1 = transitions(data, spec)
    assert np.allclose(x1[:-1, 1:], x0[1:, 1:]), "x' of one transition is x of the next (non-angle entries)"
    cost = saturating_cost(data.states, spec)
    assert np.all((0 <= cost) & (cost <= 1))
    # a scale mixture scores a flown dive as the mean of its widths' costs, as the search predicts it
    wide = dataclasses.replace(spec, cost_widths=(1.0,))
    mixed = dataclasses.replace(spec, cost_widths=(1.0, 0.1))
    narrow = dataclasses.replace(wide, cost_weights=tuple(w / 0.1**2 for w in spec.cost_weights))
    np.testing.assert_allclose(saturating_cost(data.states, mixed),
                               0.5 * (saturating_cost(data.states, wide) + saturating_cost(data.states, narrow)),
                               rtol=1e-12)


@pytest.fixture(scope="module")
def pid_log(tmp_path_factory, spec) -> Path:  # type: ignore[no-untyped-def]
    path = tmp_path_factory.mktemp("dives") / "pid.mcap"
    sc = spec.scenario
    link = make_link("sil:", scenario=sc, seed=4)
    asyncio.run(run_dive(link, sc.make_controller("pid"), tightened_by(load_envelope(), sc.envelope),
                         rate_hz=sc.control_rate_hz, duration_s=8.0, log_path=path, metadata={},
                         nav_noise=NavNoise.uniform(sc.noise_variance)))
    return path


def test_a_pid_dive_gives_the_same_features_from_its_guidance_and_filter(pid_log: Path, spec) -> None:  # type: ignore[no-untyped-def]
    log = read_episode(pid_log)
    data = episode_data(pid_log, spec, smooth=False)
    assert data.states.shape == (40, 6) and data.transitions == 39, data.note
    pid = log.controller_internals
    assert np.allclose(data.states[:, 1], np.asarray(pid["e_theta"])[:40]), "waypoint: the replayed e_theta is the PID's own"
    assert np.allclose(data.states[:, 3], np.asarray(log.telemetry_filtered["q"])[:40]), "q from the filtered state"
    assert np.allclose(data.states[1:, 5], data.actions[:-1, 0]) and data.actions[:, 0].max() > 0.5
    (x, _, _), _ = run_dataset([pid_log], spec, head=10)
    full = transitions(episode_data(pid_log, spec), spec)[0]
    assert np.allclose(x, full[:10]), "head keeps the first transitions"


def test_the_lag_feature_is_the_propeller_speed_the_vehicle_reports(explore_log: Path, spec) -> None:  # type: ignore[no-untyped-def]
    lagged = learning_spec(spec.scenario, load_envelope(), extra_state=("q", "lag.propeller_rpm"))
    data = episode_data(explore_log, lagged, smooth=False)
    raw = read_episode(explore_log).telemetry_raw
    reported = dict(zip(np.round(np.asarray(raw["t_s"], float), 6), np.asarray(raw["propeller_rpm"], float)))
    t = np.round(np.asarray(read_episode(explore_log).controller_internals["t_s"], float), 6)[: len(data.states)]
    rpm = lagged.actions.low[0] + 0.5 * (data.states[:, 4] + 1.0) * (lagged.actions.high[0] - lagged.actions.low[0])
    both = [(r, reported[k]) for r, k in zip(rpm, t) if k in reported and np.isfinite(reported[k])]
    assert len(both) > 40 and np.ptp([b[1] for b in both]) > 500, "the propeller speed varied"
    err = np.array([a - b for a, b in both])
    assert np.sqrt(np.mean(err**2)) < 30.0, "first-order lag of the applied commands = the plant's speed"
    prev = learning_spec(spec.scenario, load_envelope(), extra_state=("q", "prev.propeller_rpm"))
    prev_rpm = episode_data(explore_log, prev, smooth=False).states[:, 4]
    assert not np.allclose(prev_rpm, data.states[:, 4]), "lag and prev differ"


def test_scenario_extra_state_and_a_bad_name(tmp_path: Path) -> None:
    text = (resources.files("hil") / "scenarios" / "waypoint.toml").read_text()
    good = tmp_path / "z.toml"
    shipped = 'extra_state = ["q", "r", "lag.propeller_rpm", "z"]'
    assert shipped in text
    good.write_text(text.replace(shipped, 'extra_state = ["q", "z"]').replace("policy_inputs =", "# policy_inputs =")
                    .replace("channels =", "# channels ="))
    sc = load_scenario(str(good))
    assert learning_spec(sc, load_envelope()).state_names == ("e_psi", "e_theta", "e_u", "q", "z")
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(shipped, 'extra_state = ["depth"]'))
    with pytest.raises(ScenarioError, match="extra_state"):
        load_scenario(str(bad))
    blind = tmp_path / "blind.toml"
    blind.write_text(text.replace(shipped, 'extra_state = ["q"]'))
    with pytest.raises(LearningSpecError, match="policy_inputs"):
        learning_spec(load_scenario(str(blind)), load_envelope())


def test_smoothing_removes_noise_but_keeps_the_motion_and_the_commands(spec) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(0)
    t = np.arange(120) * spec.dt_s
    truth = np.stack([wrap_angle(3.0 + 0.05 * t), 0.3 * np.sin(0.5 * t), 0.5 - 0.02 * t, 0.1 * np.cos(t),
                      0.05 * t / t[-1], np.zeros_like(t)], axis=1)  # e_psi crosses +pi at t ~ 2.8 s
    noisy = truth + 0.07 * rng.standard_normal(truth.shape)
    noisy[:, 5] = rng.uniform(-1, 1, len(t))  # prev.propeller_rpm: an exact command, never smoothed
    noisy[60] = np.nan  # a lost tick splits the runs
    out = smooth_features(noisy, spec)
    assert np.array_equal(out[:, 5], noisy[:, 5], equal_nan=True) and np.isnan(out[60]).all()
    ok = np.isfinite(noisy).all(axis=1)
    err_raw = np.abs(wrap_angle(noisy[ok, :5] - truth[ok, :5])).mean()
    err_smooth = np.abs(wrap_angle(out[ok, :5] - truth[ok, :5])).mean()
    assert err_smooth < 0.6 * err_raw, (err_smooth, err_raw)
    assert np.all(np.abs(out[ok, 0]) <= np.pi), "angle errors stay wrapped"
    off = smooth_features(noisy, dataclasses.replace(spec, smoothing_s=0.0))
    assert np.array_equal(off, noisy, equal_nan=True)


def test_channels_mask_the_policy_inputs_by_action(tmp_path: Path) -> None:
    text = (resources.files("hil") / "scenarios" / "waypoint.toml").read_text()
    shipped = next(line for line in text.splitlines() if line.startswith("channels ="))
    sc = load_scenario("waypoint")
    spec = learning_spec(sc, tightened_by(load_envelope(), sc.envelope))
    inputs = [spec.state_names[i] for i in spec.policy_inputs]
    mask = dict(zip(spec.actions.names, spec.policy_mask))
    assert [n for n, m in zip(inputs, mask["elevator_rad"]) if m] == ["e_theta", "q"]
    assert [n for n, m in zip(inputs, mask["rudder_rad"]) if m] == ["e_psi", "r"]
    assert [n for n, m in zip(inputs, mask["propeller_rpm"]) if m] == ["e_u", "lag.propeller_rpm"]
    path = tmp_path / "chan.toml"
    path.write_text(text.replace(shipped, 'channels = { rudder_rad = ["e_psi", "r"] }'))
    sc = load_scenario(path)
    spec = learning_spec(sc, tightened_by(load_envelope(), sc.envelope))
    mask = dict(zip(spec.actions.names, spec.policy_mask))
    assert all(mask["propeller_rpm"]) and all(mask["elevator_rad"]), "an action not named keeps every input"
    assert spec.policy_signs is None, "no sign written, every gain free"
    path.write_text(text.replace(shipped, 'channels = { propeller_rpm = ["+e_u", "lag.propeller_rpm"], '
                                          'elevator_rad = ["-e_theta", "q"] }'))
    sc = load_scenario(path)
    spec = learning_spec(sc, tightened_by(load_envelope(), sc.envelope))
    signs = dict(zip(spec.actions.names, spec.policy_signs))
    assert dict(zip(inputs, signs["propeller_rpm"])) == {**dict.fromkeys(inputs, 0), "e_u": 1}
    assert dict(zip(inputs, signs["elevator_rad"])) == {**dict.fromkeys(inputs, 0), "e_theta": -1}
    assert not any(signs["rudder_rad"])
    assert [n for n, m in zip(inputs, dict(zip(spec.actions.names, spec.policy_mask))["elevator_rad"]) if m] == ["e_theta", "q"]
    config = pilco_config(spec, np.zeros(spec.state_dim), np.eye(spec.state_dim), Recipe(), seed=0)
    assert np.array_equal(config.linear_signs, np.array(spec.policy_signs, float)), "the search gets the signs"
    path.write_text(text.replace(shipped, 'channels = { rudder_rad = ["z"] }'))
    sc = load_scenario(path)  # z is a valid name, but the waypoint policy does not see it
    with pytest.raises(LearningSpecError, match="not among the policy's inputs"):
        learning_spec(sc, tightened_by(load_envelope(), sc.envelope))
    assert learning_spec(sc, load_envelope(), extra_state=("q", "r")).policy_mask is None, "an override sets them aside"


def test_input_bounds_bound_the_named_policy_inputs(tmp_path: Path) -> None:
    text = (resources.files("hil") / "scenarios" / "depth.toml").read_text()
    path = tmp_path / "bounded.toml"
    shipped = next(line for line in text.splitlines() if line.startswith("input_bounds ="))
    path.write_text(text.replace(shipped, "input_bounds = { e_z = 1.5, q = 0.2 }"))
    sc = load_scenario(path)
    spec = learning_spec(sc, tightened_by(load_envelope(), sc.envelope))
    inputs = [spec.state_names[i] for i in spec.policy_inputs]
    # a bounded input takes its own place among the policy's inputs, in the same channel
    assert list(zip(inputs, spec.policy_bounds)) == [
        ("e_psi", 0.0), ("e_theta", 0.0), ("e_u", 0.0), ("e_z", 1.5), ("q", 0.2), ("r", 0.0), ("lag.propeller_rpm", 0.0)]
    elevator = dict(zip(spec.actions.names, spec.policy_mask))["elevator_rad"]
    assert [n for n, m in zip(inputs, elevator) if m] == ["e_theta", "e_z", "q"]
    assert learning_spec(load_scenario("waypoint"), load_envelope()).policy_bounds == ()
    learner = PilcoLearner(pilco_config(spec, np.zeros(spec.state_dim), np.eye(spec.state_dim), Recipe(), seed=0))
    flown = learner.numpy_policy()  # what the controller flies bounds what the rollouts bound
    assert learner.spec.policy_bounds == flown.input_bounds == spec.policy_bounds
    with pytest.raises(ConfigError, match="does not match"):  # a warm start from another map of the inputs
        learner.set_policy(dataclasses.replace(flown, input_bounds=()))
    path.write_text(text.replace(shipped, "input_bounds = { z = 1.0 }"))
    sc = load_scenario(path)  # z is in the learned state, but the depth policy does not see it
    with pytest.raises(LearningSpecError, match="input_bounds"):
        learning_spec(sc, tightened_by(load_envelope(), sc.envelope))


def test_navigation_error_is_a_lasting_error_on_the_named_policy_inputs(tmp_path: Path) -> None:
    text = (resources.files("hil") / "scenarios" / "depth.toml").read_text()
    path = tmp_path / "nav.toml"
    body = "\n".join(line for line in text.splitlines() if not line.startswith("navigation_error ="))
    bounds = next(line for line in text.splitlines() if line.startswith("input_bounds ="))
    path.write_text(body.replace(bounds, bounds + "\nnavigation_error = { e_z = [0.03, 2.0], e_theta = [0.02, 1.0] }"))
    sc = load_scenario(path)
    spec = learning_spec(sc, tightened_by(load_envelope(), sc.envelope))
    names = spec.state_names
    got = {names[i]: (var, corr) for i, var, corr in spec.navigation_error}
    # the variance of each, and its correlation over one 0.2 s tick
    assert sorted(got) == ["e_theta", "e_z"]
    assert got["e_z"] == pytest.approx((0.03**2, np.exp(-0.2 / 2.0)))
    assert got["e_theta"] == pytest.approx((0.02**2, np.exp(-0.2 / 1.0)))
    learner = PilcoLearner(pilco_config(spec, np.zeros(spec.state_dim), np.eye(spec.state_dim), Recipe(), seed=0))
    assert learner.spec.correlated_noise == spec.navigation_error
    path.write_text(body.replace(bounds, bounds + "\nnavigation_error = { z = [0.03, 1.0] }"))
    sc = load_scenario(path)  # z is in the learned state, but the depth policy does not see it
    with pytest.raises(LearningSpecError, match="navigation_error"):
        learning_spec(sc, tightened_by(load_envelope(), sc.envelope))


def test_the_search_counts_the_cost_from_where_the_task_metric_starts(tmp_path: Path) -> None:
    """Depth's metric starts after the descent (20 s): its 30 s window at 5 Hz counts from step 100,
    and the learner's rollout with it; waypoint's metric is the whole dive; a depth window that
    ends before the metric starts counts every step."""
    depth = learning_spec(load_scenario("depth"), load_envelope())
    assert depth.cost_from == 100 == round(depth.scenario.task.metric_from_s / depth.dt_s)
    learner = PilcoLearner(pilco_config(depth, np.zeros(depth.state_dim), np.eye(depth.state_dim), Recipe(), seed=0))
    assert learner.spec.cost_from == 100
    assert learning_spec(load_scenario("waypoint"), load_envelope()).cost_from == 0
    text = (resources.files("hil") / "scenarios" / "depth.toml").read_text()
    short = tmp_path / "short.toml"
    short.write_text(text.replace("duration_s = 30.0", "duration_s = 12.0", 1))
    spec = learning_spec(load_scenario(short), load_envelope())
    assert (spec.horizon, spec.cost_from) == (60, 0)


def test_measurement_noise_is_what_smoothing_removed_pooled_by_ticks(explore_log: Path, spec) -> None:  # type: ignore[no-untyped-def]
    smoothed, raw = episode_data(explore_log, spec), episode_data(explore_log, spec, smooth=False)
    i_rpm = spec.state_names.index("prev.propeller_rpm")
    var = smoothed.residual_var
    assert var[i_rpm] == 0.0, "an exact command carries no measurement noise"
    measured = [i for i in range(spec.state_dim) if i != i_rpm]
    assert np.all(var[measured] > 0) and np.all(var[measured] < raw.states[:, measured].var(axis=0))
    diff = raw.states - smoothed.states
    assert var[measured] == pytest.approx(np.nanmean(diff[:, measured] ** 2, axis=0))
    assert np.all(raw.residual_var == 0.0) and measurement_noise([]) is None
    # pooled by ticks: a 3x longer episode with 4x the variance
    long = dataclasses.replace(smoothed, states=np.zeros((3 * len(smoothed.states), spec.state_dim)), residual_var=4 * var)
    np.testing.assert_allclose(measurement_noise([smoothed, long]), (var + 3 * 4 * var) / 4)


def test_truncated_log_still_contributes_and_says_so(explore_log: Path, spec, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    cut = tmp_path / "killed.mcap"
    raw = explore_log.read_bytes()
    cut.write_bytes(raw[: int(len(raw) * 0.9)])
    bad = tmp_path / "garbage.mcap"
    bad.write_bytes(b"not an mcap file at all")
    (x, u, y), infos = run_dataset([explore_log, cut, bad], spec)
    by_name = {i.path.name: i for i in infos}
    assert by_name["killed.mcap"].recovered and "recovered" in by_name["killed.mcap"].note
    assert 0 < by_name["killed.mcap"].transitions <= 59
    assert by_name["garbage.mcap"].transitions == 0 and "unreadable" in by_name["garbage.mcap"].note
    assert len(x) == 59 + by_name["killed.mcap"].transitions


def test_training_data_reads_a_run_directory_as_a_training_saw_it(explore_log: Path, spec, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    for rel in ("episodes/000-random.mcap", "episodes/001-random.mcap", "episodes/003-policy.mcap",
                "tests/002-policy.mcap", "tests/pid.mcap"):
        (tmp_path / rel).parent.mkdir(exist_ok=True)
        (tmp_path / rel).write_bytes(explore_log.read_bytes())
    one = len(run_dataset([explore_log], spec)[0][0])
    td = training_data(tmp_path, spec)
    # the learning dives first, then each test (at most a horizon), then the PID baseline's head
    assert [i.path.name for i in td.infos] == ["000-random.mcap", "001-random.mcap", "003-policy.mcap",
                                               "002-policy.mcap", "pid.mcap"]
    assert len(td.transitions[0]) == 5 * one and len(td.dives) == 3 and td.starts.shape == (3, spec.state_dim)
    assert td.pid_head is not None and len(td.pid_head[0]) == one
    assert td.cruise is not None and len(td.cruise) == max(0, one - spec.horizon)
    # before episode 3: what training at that point had, the dive 3 and its test not yet flown
    early = training_data(tmp_path, spec, before=3)
    assert [i.path.name for i in early.infos] == ["000-random.mcap", "001-random.mcap", "002-policy.mcap", "pid.mcap"]
    assert np.array_equal(early.transitions[0], np.concatenate([td.transitions[0][:2 * one], td.transitions[0][3 * one:]]))


def test_breach_probability_matches_the_gaussian_tail() -> None:
    mean = np.zeros((10, 2))
    mean[:, 0] = np.linspace(0, 0.5, 10)
    cov = np.tile(np.diag([0.01, 1.0]), (10, 1, 1))
    p, per = breach_probability({"state_mean": mean, "state_cov": cov}, [BreachLimit("pitch", 0, -0.7, 0.7)])
    from scipy.stats import norm

    assert per["pitch"] == pytest.approx(norm.sf(0.2 / 0.1) + norm.cdf(-1.2 / 0.1))
    assert p == pytest.approx(per["pitch"])


def test_initial_distribution_has_a_floor() -> None:
    m, c = initial_distribution(np.array([[1.0, 2.0]]))
    assert np.allclose(m, [1, 2]) and np.all(np.linalg.eigvalsh(c) > 0)


def test_run_state_resumes_and_refuses_another_campaign(tmp_path: Path) -> None:
    def settings(**kw: Any) -> CampaignSettings:
        return CampaignSettings(**{"scenario": "waypoint", "scenario_file": "waypoint", "seed": 1, **kw})

    s = RunState.open(tmp_path, settings(episodes=3))
    s.episodes.append({"index": 0})
    s.save()
    again = RunState.open(tmp_path, settings(episodes=5, recipe=Recipe(limit_penalty=2.0)))
    assert again.episodes == [{"index": 0}] and again.settings.episodes == 5
    assert RunState.open(tmp_path).settings == again.settings, "without settings: the recorded ones"
    with pytest.raises(RunDirError, match="seed"):
        RunState.open(tmp_path, settings(seed=2))
    (tmp_path / "campaign.json").write_text("{ broken")
    with pytest.raises(RunDirError, match="unreadable"):
        RunState.open(tmp_path, settings())


def test_a_version_1_run_directory_resumes_with_its_settings(tmp_path: Path) -> None:
    v1 = {"scenario": "depth", "scenario_file": "depth", "seed": 2, "link": "sil:", "max_episodes": 8, "n_random": 2,
          "explore": "pid", "policy_init": "random", "revive_saturated": True, "stop_on_success": False,
          "breach_threshold": 0.2, "policy_maxiter": 40, "policy_seconds": 0.0, "limit_penalty": 1.0,
          "learn_pitch_limit_deg": None, "warm_start": "best", "on_refusal": "random", "policy_noise": True, "yes": True}
    (tmp_path / "campaign.json").write_text(json.dumps({"format_version": 1, "settings": v1, "episodes": [{"index": 0}],
                                                        "trainings": [], "pid": None}))
    state = RunState.open(tmp_path)
    assert state.settings.episodes == 8 and state.settings.random_episodes == 2 and state.settings.seed == 2
    assert state.settings.recipe == Recipe(exploration="pid", revive_saturated=True, limit_penalty=1.0,
                                           warm_start="best", policy_seconds=0.0)
    assert state.episodes == [{"index": 0}]


def test_dive_with_a_broken_policy_file_is_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "policy.json"
    bad.write_text(json.dumps({"format": "mullaya-pilco-policy", "version": 1}))
    result = CliRunner().invoke(main, ["dive", "--scenario", "waypoint", "--controller", "policy", "--policy", str(bad),
                                       "--log-dir", str(tmp_path / "logs")])
    assert result.exit_code == 1 and isinstance(result.exception, SystemExit), result.exception
    assert result.output.startswith("Error: PolicyFile") and len(result.output.strip().splitlines()) == 1, result.output
    assert "policy" in result.output.lower()
    assert not (tmp_path / "logs").exists()


def test_dive_with_a_tampered_policy_file_is_one_line_and_arms_nothing(tmp_path: Path) -> None:
    from hil.pilco.policy_file import NumpyPolicy, save_policy

    path = tmp_path / "policy.json"
    save_policy(path, NumpyPolicy("linear", 1, 1, (), (0,), np.array([1.0]),
                                  {"weights": np.array([[0.5]]), "bias": np.array([0.1])}))
    doc = json.loads(path.read_text())
    doc["arrays"]["bias"] = [0.9]  # a changed gain, the recorded hash left as it was
    path.write_text(json.dumps(doc))
    result = CliRunner().invoke(main, ["dive", "--scenario", "waypoint", "--controller", "policy", "--policy", str(path),
                                       "--log-dir", str(tmp_path / "logs")])
    assert result.exit_code == 1 and isinstance(result.exception, SystemExit), result.exception
    assert result.output.startswith("Error: PolicyFileHashError: ") and "hash mismatch" in result.output
    assert len(result.output.strip().splitlines()) == 1, result.output
    assert not (tmp_path / "logs").exists()


def test_summary_ranks_a_completed_test_before_a_short_aborted_one(tmp_path: Path) -> None:
    from hil.learning.campaign import Campaign, CampaignHooks

    sc = load_scenario("path")
    spec = learning_spec(sc, load_envelope())
    state = RunState.open(tmp_path / "run", CampaignSettings("path", "path"))
    state.episodes = [
        {"index": 2, "controller": "policy", "rmse_m": 2.2, "test_aborted": True, "policy_hash": "a"},  # cut short at 10 s
        {"index": 3, "controller": "policy", "rmse_m": 6.6, "test_aborted": False, "policy_hash": "b"},
        {"index": 4, "controller": "policy", "rmse_m": 7.0, "test_aborted": False, "policy_hash": "c"},
    ]
    state.trainings = [{"iteration": i, "policy_hash": h, "policy": f"policies/policy-00{i}.json"}
                       for i, h in ((1, "a"), (2, "b"), (3, "c"))]
    camp = Campaign(state, spec, flyer=None, hooks=CampaignHooks())  # type: ignore[arg-type]
    best = camp.summary()["pilco_best"]
    # the summary names the policy to fly on: the best test's, not the last training's
    assert best["index"] == 3 and best["policy"] == "policies/policy-002.json"


def test_a_learning_pitch_limit_tightens_the_penalty_and_breach_check_only_inward(tmp_path: Path) -> None:
    def pitch_limit(learn_deg: float | None, envelope_deg: float) -> float:
        envelope = dataclasses.replace(load_envelope(), max_pitch_rad=np.radians(envelope_deg))
        spec = learning_spec(load_scenario("waypoint"), envelope)
        (lim,) = [lim for lim in spec.breach_limits(learn_deg) if lim.name == "pitch"]
        assert lim.low == -lim.high
        return float(np.degrees(lim.high))

    assert pitch_limit(None, 45.0) == pytest.approx(45.0)
    assert pitch_limit(None, 30.0) == pytest.approx(30.0), "the envelope's, passed whole"
    assert pitch_limit(30.0, 45.0) == pytest.approx(30.0)
    assert pitch_limit(60.0, 45.0) == pytest.approx(45.0), "never wider than the envelope"


def test_warm_start_is_the_best_flown_policy_and_skips_refused_ones() -> None:
    trainings = [{"iteration": i, "policy_hash": f"h{i}", "refused": i == 4} for i in (1, 2, 3, 4)]
    episodes = [
        {"index": 0, "controller": "random", "cost": 5.0},  # random dives never warm-start a policy
        {"index": 2, "controller": "policy", "policy_hash": "h1", "cost": 40.0},
        {"index": 3, "controller": "policy", "policy_hash": "h2", "cost": 14.8},
        {"index": 4, "controller": "policy", "policy_hash": "h3", "cost": 39.0},
    ]
    assert warm_start_iteration(episodes, trainings, "best", 5) == 2
    assert warm_start_iteration(episodes, trainings, "last", 5) == 4
    assert warm_start_iteration([], trainings[:1], "best", 2) == 1, "nothing flown yet: the previous training"
    # A policy that passed its test course wins over a cheaper learning dive; a cut-short dive loses.
    episodes[3]["success"] = True
    assert warm_start_iteration(episodes, trainings, "best", 5) == 3
    episodes[3].update(success=False, aborted=True, cost=1.0)
    assert warm_start_iteration(episodes, trainings, "best", 5) == 2
    with pytest.raises(ValueError, match="warm_start"):
        warm_start_iteration(episodes, trainings, "newest", 5)


def test_start_heading_spread_is_drawn_per_seed_and_leaves_positions_alone() -> None:
    import math

    from hil.commands.compose import sample_start

    shipped = load_scenario("waypoint")
    assert shipped.start.heading_sd_rad == 0.0
    sc = dataclasses.replace(shipped, start=dataclasses.replace(shipped.start, heading_sd_rad=math.radians(15.0)))
    headings = np.array([sample_start(sc, s)[0][5] for s in range(200)])
    assert abs(headings.mean() - math.pi / 4) < 0.06 and 0.2 < headings.std() < 0.33
    assert sample_start(sc, 7) == sample_start(sc, 7), "a seed repeats"
    level = dataclasses.replace(sc, start=dataclasses.replace(sc.start, heading_sd_rad=0.0))
    assert sample_start(level, 7)[0][:3] == sample_start(sc, 7)[0][:3]
    assert sample_start(level, 7)[0][5] == pytest.approx(math.pi / 4)


def test_the_controller_computes_the_lag_the_dataset_recomputes(tmp_path: Path) -> None:
    """The online recurrence (controller) and the offline one (memory_columns) agree on the same actions,
    for the propeller's lag and a fin's (a policy's memory of its own elevator, docs/learning.md)."""
    from hil.learning.spec import memory_columns

    sc = load_scenario("waypoint")
    lagged = learning_spec(sc, load_envelope(), extra_state=("q", "r", "lag.propeller_rpm", "lag.elevator_rad"))
    assert {"lag.propeller_rpm", "lag.elevator_rad"} <= set(lagged.state_names)
    path = tmp_path / "lag.mcap"
    asyncio.run(run_dive(make_link("sil:", scenario=sc, seed=5), ExploreController(lagged, seed=5),
                         tightened_by(load_envelope(), sc.envelope), rate_hz=sc.control_rate_hz, duration_s=6.0,
                         log_path=path, metadata={}, nav_noise=NavNoise.uniform(sc.noise_variance)))
    internals = read_episode(path).controller_internals
    requested = np.stack([np.asarray(internals[f"a.{n}"], float) for n in lagged.actions.names], axis=1)
    offline = memory_columns(requested, lagged)
    for name in ("lag.propeller_rpm", "lag.elevator_rad"):
        online = np.asarray(internals[f"x.{name}"], float)
        assert len(online) == round(6.0 * sc.control_rate_hz) and np.ptp(online) > 0.05, name
        np.testing.assert_allclose(online, offline[name], atol=1e-12, err_msg=name)


def test_a_training_without_a_wall_clock_cap_repeats_exactly(explore_log: Path, spec) -> None:  # type: ignore[no-untyped-def]
    from hil.learning.train import train_policy

    data, infos = run_dataset([explore_log], spec)
    starts = np.array([i.states[0] for i in infos])
    runs = [train_policy(spec, data, starts, Recipe(policy_iterations=4, policy_seconds=0.0), seed=3) for _ in range(2)]
    (a, ra), (b, rb) = runs
    assert set(a.params) == set(b.params)
    for key in a.params:
        np.testing.assert_array_equal(np.asarray(a.params[key]), np.asarray(b.params[key]))
    assert ra.predicted_cost == rb.predicted_cost and ra.optimiser_message == rb.optimiser_message
    assert "StopIteration" not in ra.optimiser_message, "no wall-clock stop (the budget stops by StopIteration)"
    # the record says what the numbers were computed with: a seeded campaign repeats only there
    import scipy
    assert ra.environment["numpy"] == np.__version__ and ra.environment["scipy"] == scipy.__version__
    assert {"python", "jax", "jaxlib"} <= set(ra.as_dict()["environment"])


def test_a_predicted_breach_re_optimises_with_a_heavier_penalty_then_refuses(explore_log: Path, spec) -> None:  # type: ignore[no-untyped-def]
    from hil.learning.train import train_policy

    data, infos = run_dataset([explore_log], spec)
    starts = np.array([i.states[0] for i in infos])
    for penalty, weighted in ((5.0, "weighted 20 per step"), (30.0, "weighted 30 per step")):
        # A threshold below zero: every policy passes it, so the re-optimisation and the refusal run.
        recipe = Recipe(breach_threshold=-1.0, policy_iterations=2, policy_seconds=0.0, limit_penalty=penalty)
        _, report = train_policy(spec, data, starts, recipe, seed=3)
        assert report.penalised and report.refused
        assert any(weighted in note for note in report.notes), report.notes
        assert report.policy_evals > 0 and np.isfinite(report.objective_start) and np.isfinite(report.objective_end)


def test_a_gp_fit_that_fails_numerically_is_retried_and_counted_in_the_report(explore_log: Path, spec, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """The first fit (and the warm one) raises as a non-PD Gram matrix would; the retry succeeds."""
    import hil.pilco.learner as learner_module
    from hil.learning.train import train_policy
    from hil.pilco.errors import NotPositiveDefiniteError

    data, infos = run_dataset([explore_log], spec)
    starts = np.array([i.states[0] for i in infos])
    real, calls = learner_module.fit_gp, []

    def flaky(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(kwargs.get("init"))
        if len(calls) == 1:
            raise NotPositiveDefiniteError("injected: Gram matrix not positive definite")
        return real(*args, **kwargs)

    monkeypatch.setattr(learner_module, "fit_gp", flaky)
    _, first = train_policy(spec, data, starts, Recipe(policy_iterations=2, policy_seconds=0.0), seed=3)
    assert first.numerics["gp_fit_retries"] == 1 and len(calls) == 2
    assert any("gp_fit_retries 1" in note for note in first.notes), first.notes
    # a warm start that fails is retried from the heuristic start, not lost
    calls.clear()
    warm = learner_module.GPHyperparameters(np.ones((spec.state_dim, spec.state_dim + spec.action_dim)),
                                            np.ones(spec.state_dim), 1e-2 * np.ones(spec.state_dim))
    _, second = train_policy(spec, data, starts, Recipe(policy_iterations=2, policy_seconds=0.0), seed=3,
                             previous_hyper=warm)
    assert second.numerics["gp_fit_retries"] == 1 and calls[0] is warm and calls[1] is None
    assert np.isfinite(second.predicted_cost)


def test_perturbed_pid_exploration_stays_near_the_pid_and_excites_every_actuator(tmp_path: Path) -> None:
    """``--explore pid``: the depth PID on the training course, plus noise that does not follow the state."""
    sc = load_scenario("depth")
    env = tightened_by(load_envelope(), sc.envelope)
    spec = learning_spec(sc, env)

    def fly(controller, name):  # type: ignore[no-untyped-def]
        path = tmp_path / f"{name}.mcap"
        result = asyncio.run(run_dive(make_link("sil:", scenario=sc, seed=7), controller, env, rate_hz=sc.control_rate_hz,
                                      duration_s=sc.training.duration_s, log_path=path, metadata={},
                                      nav_noise=NavNoise.uniform(sc.noise_variance)))
        return result, read_episode(path)

    result, log = fly(PerturbedBaselineController(spec, sc.make_controller("pid", "train"), seed=7), "perturbed")
    _, pid_log = fly(sc.make_controller("pid", "train"), "pid")
    assert result.abort is None
    internals = log.controller_internals
    actions = np.stack([np.asarray(internals[f"a.{n}"]) for n in spec.actions.names], axis=1)
    base = np.stack([np.asarray(internals[f"base.{n}"]) for n in spec.actions.names], axis=1)
    noise = actions - base
    # Every actuator is excited, by about the configured 0.25 of its half-range (clipping aside).
    assert np.all(noise.std(axis=0) > 0.1) and np.all(noise.std(axis=0) < 0.4), noise.std(axis=0)
    # ...and the dive still leaves the surface like the PID's own, which random actuation does not.
    depth, pid_depth = np.asarray(log.telemetry_filtered["z"]), np.asarray(pid_log.telemetry_filtered["z"])
    assert depth[-1] > 1.5 and abs(depth[-1] - pid_depth[-1]) < 1.5, (depth[-1], pid_depth[-1])
    # The shipped window covers the descent and the hold (docs/learning.md, "Depth's 30 s learning
    # dive"): over its last 5 s the PID is within 0.5 m of the held depth. Over 12 s it was at 3 m.
    assert sc.course.hold_depth_m is not None
    t = np.asarray(pid_log.telemetry_filtered["t_s"])
    late = pid_depth[t > t[-1] - 5.0]
    assert late.size >= 20 and np.all(np.abs(late - sc.course.hold_depth_m) < 0.5), late
    data = episode_data(tmp_path / "perturbed.mcap", spec, smooth=False)
    assert data.transitions >= 55, data.note
    # The model learns from the commands the envelope let through: the fins as perturbed (the
    # propeller's start is rate-limited by the envelope).
    fins = [spec.actions.names.index(n) for n in ("elevator_rad", "rudder_rad")]
    assert np.allclose(data.actions[1:-1, fins], np.clip(actions[1 : len(data.actions) - 1, fins], -1, 1), atol=0.02)
