"""Scenario files: the shipped values match the paper, and broken files fail with clear errors."""

from __future__ import annotations

import copy
import math
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hil.scenario import (
    ScenarioError,
    list_scenarios,
    load_scenario,
    scenario_data,
    scenario_from_dict,
)


def shipped(name: str) -> str:
    return (resources.files("hil") / "scenarios" / f"{name}.toml").read_text(encoding="utf-8")


def data(name: str) -> dict[str, Any]:
    return copy.deepcopy(tomllib.loads(shipped(name)))


def test_shipped_scenarios() -> None:
    assert list_scenarios() == ["depth", "depth3", "path", "waypoint"]


def test_waypoint_matches_the_paper() -> None:
    sc = load_scenario("waypoint")
    assert sc.kind == "waypoint" and sc.control_rate_hz == 5.0 and sc.dt_s == pytest.approx(0.2)
    assert sc.noise_variance == 0.005 and sc.start.position_variance_m2 == 0.2
    assert sc.start.eta == pytest.approx((0, 0, 0, 0, 0, math.pi / 4))
    assert sc.start.nu == pytest.approx((0.5, 0, 0, 0, 0, 0))
    assert sc.targets("test") == ((30.0, 30.0, 10.0), (90.0, 100.0, 10.0))
    assert sc.targets("train") == ((40.0, 40.0, 10.0),) and sc.training.duration_s == 12.0
    assert sc.course.desired_surge_m_s == 1.2
    assert (sc.course.switch_radius_m, sc.course.stop_radius_m) == (3.0, 1.0)
    assert sc.duration_s("test") == 400.0 and sc.duration_s("train") == 12.0
    assert (sc.paper.pid, sc.paper.pilco, sc.paper.episodes) == (240.2, 113.8, 25)
    assert sc.envelope.max_heading_change_rad == pytest.approx(math.pi)
    assert sc.policy.state_names == ("e_psi", "e_theta", "e_u") and sc.policy.sparse_gp_limit == 200 and sc.policy.inducing_points == 100
    assert sc.policy.actions == ("propeller_rpm", "elevator_rad", "rudder_rad")


def test_depth_variants_match_the_paper() -> None:
    sc = load_scenario("depth")
    assert sc.policy.state_names == ("e_psi", "e_theta", "e_u", "e_z") and sc.policy.sparse_gp_limit == 200
    assert sc.targets("train") == ((40.0, 40.0, 5.0),)
    assert sc.targets("test") == ((30.0, 30.0, 5.0), (90.0, 100.0, 5.0))
    assert sc.kind == "depth" and sc.course.hold_depth_m == 5.0
    three = load_scenario("depth3")
    assert three.targets("test") == ((30.0, 30.0, 5.0), (70.0, 70.0, 3.0), (90.0, 100.0, 5.0))


def test_a_file_on_top_of_a_base(tmp_path: Path) -> None:
    # depth3 is depth with its own name, description and test targets, and nothing else.
    depth, three = scenario_data("depth")[0], scenario_data("depth3")[0]
    assert "base" not in three["scenario"] and three["guidance"]["targets_m"][1] == [70.0, 70.0, 3.0]
    for table in ("scenario", "guidance"):
        kept = {k: v for k, v in three[table].items() if k not in ("name", "description", "targets_m")}
        assert kept == {k: v for k, v in depth[table].items() if k not in ("name", "description", "targets_m")}
    assert {k: v for k, v in three.items() if k not in ("scenario", "guidance")} == \
        {k: v for k, v in depth.items() if k not in ("scenario", "guidance")}
    # A user's file on a shipped base: a key replaces the base's, a nested table merges key by key.
    mine = tmp_path / "mine.toml"
    mine.write_text('[scenario]\nbase = "waypoint"\nname = "mine"\n[training]\nduration_s = 8.0\n'
                    '[controller.loops.speed]\nkp = 700.0\n')
    sc, way = load_scenario(mine), load_scenario("waypoint")
    assert (sc.name, sc.source, sc.training.duration_s) == ("mine", str(mine), 8.0)
    assert sc.targets("train") == way.targets("train") and sc.policy == way.policy
    speed, way_speed = sc.controller.loops["speed"], way.controller.loops["speed"]
    assert speed.kp == 700.0 and (speed.ki, speed.out_max) == (way_speed.ki, way_speed.out_max)
    # A base by path is found beside the file that names it, and chains.
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "on_mine.toml").write_text('[scenario]\nbase = "../mine.toml"\nname = "two"\n')
    two = load_scenario(tmp_path / "sub" / "on_mine.toml")
    assert (two.name, two.training.duration_s, two.controller.loops["speed"].kp) == ("two", 8.0, 700.0)


def test_a_bad_base_is_one_clear_error(tmp_path: Path) -> None:
    def write(name: str, base: str) -> Path:
        (tmp_path / name).write_text(f'[scenario]\nbase = {base}\n')
        return tmp_path / name

    with pytest.raises(ScenarioError, match=r"a\.toml: \[scenario\]\.base: unknown scenario 'nope'"):
        load_scenario(write("a.toml", '"nope"'))
    with pytest.raises(ScenarioError, match=r"b\.toml: \[scenario\]\.base: cannot read scenario file .*missing\.toml"):
        load_scenario(write("b.toml", '"missing.toml"'))
    with pytest.raises(ScenarioError, match=r"c\.toml: \[scenario\]\.base: expected a scenario name or a file path, got 3"):
        load_scenario(write("c.toml", "3"))
    write("d.toml", '"e.toml"')
    with pytest.raises(ScenarioError, match=r"\[scenario\]\.base: a cycle, .*e\.toml -> .*d\.toml -> .*e\.toml"):
        load_scenario(write("e.toml", '"d.toml"'))
    # The merged file is checked as any other: a key the base lacks is refused.
    (tmp_path / "f.toml").write_text('[scenario]\nbase = "depth"\n[training]\nno_such_knob = 1\n')
    with pytest.raises(ScenarioError, match="no_such_knob"):
        load_scenario(tmp_path / "f.toml")


def test_path_matches_the_paper() -> None:
    sc = load_scenario("path")
    assert sc.control_rate_hz == 10.0 and sc.noise_variance == 0.001
    assert sc.start.eta == pytest.approx((60, 3, 1, 0, 0, 3 * math.pi / 4))
    assert sc.kind == "path"
    assert sc.course.timed_path().position(0.0) == pytest.approx([60.0, 0.0, 2.0])
    assert sc.course.duration_s == 100.0 and sc.training.duration_s == 20.0 and sc.duration_s("test") == 100.0
    assert (sc.course.gains.delta_y_m, sc.course.gains.k_y, sc.course.max_speed_m_s) == (150.0, 1.0, 2.5)
    assert sc.policy.state_names == ("e_mu", "e_upsilon", "e_chi") and sc.policy.sparse_gp_limit == 200
    assert sc.targets("test") == ()


def test_load_by_path_and_a_user_copy(tmp_path: Path) -> None:
    copy_path = tmp_path / "mine.toml"
    copy_path.write_text(shipped("waypoint").replace("desired_surge_m_s = 1.2", "desired_surge_m_s = 1.0"))
    sc = load_scenario(copy_path)
    assert sc.course.desired_surge_m_s == 1.0
    assert sc.source == str(copy_path)
    assert load_scenario(str(copy_path)).name == "waypoint"


def test_scenario_is_frozen() -> None:
    sc = load_scenario("waypoint")
    with pytest.raises(AttributeError):
        sc.name = "x"  # type: ignore[misc]
    with pytest.raises(TypeError):
        sc.controller.loops["speed"] = None  # type: ignore[index]


def _set(d: dict, dotted: str, value: Any) -> None:
    *parents, last = dotted.split(".")
    for p in parents:
        d = d[p]
    if value is _DELETE:
        del d[last]
    else:
        d[last] = value


_DELETE = object()

BROKEN = [
    # (scenario, dotted key, new value, expected fragment of the message)
    ("waypoint", "guidance.switch_radius", 3.0, r"\[guidance\].*unknown key.*switch_radius"),
    ("waypoint", "extra", {"a": 1}, r"top level.*unknown key.*extra"),
    ("waypoint", "guidance.switch_radius_m", "three", r"\[guidance\]\.switch_radius_m: expected a number"),
    ("waypoint", "guidance.switch_radius_m", True, r"switch_radius_m: expected a number, got bool"),
    ("waypoint", "guidance.desired_surge_m_s", _DELETE, r"\[guidance\]: missing required key 'desired_surge_m_s'"),
    ("waypoint", "envelope", _DELETE, r"missing required key 'envelope'"),
    ("waypoint", "guidance.stop_radius_m", 4.0, r"stop_radius_m: 4.0 exceeds switch_radius_m"),
    ("waypoint", "guidance.targets_m", [[30.0, 30.0, 10.0], [900.0, 100.0, 10.0]], r"outside the geofence"),
    ("waypoint", "guidance.targets_m", [[30.0, 30.0]], r"targets_m\[0\]: expected \[x, y, z\]"),
    ("waypoint", "guidance.targets_m", [], r"at least one target"),
    ("waypoint", "training.targets_m", [[40.0, 40.0, 25.0]], r"\[training\]\.targets_m.*max_depth_m"),
    ("waypoint", "training.duration_s", 1000.0, r"duration_s exceeds \[envelope\]\.max_duration_s"),
    ("waypoint", "start.position_m", [0.0, 0.0], r"\[start\]\.position_m: expected 3 numbers, got 2"),
    ("waypoint", "start.position_m", [-500.0, 0.0, 0.0], r"\[start\]\.position_m .* outside the geofence"),
    ("waypoint", "scenario.kind", "hover", r"\[scenario\]\.kind: must be one of depth, path, waypoint"),
    ("waypoint", "scenario.control_rate_hz", 0.0, r"control_rate_hz: must be > 0"),
    ("waypoint", "scenario.noise_variance", -0.1, r"noise_variance: must be >= 0"),
    ("waypoint", "policy.state", ["e_psi", "e_chi", "e_u"], r"unknown name 'e_chi'"),
    ("waypoint", "policy.cost_weights", [1.0, 1.0], r"cost_weights: expected 3 numbers, got 2"),
    ("waypoint", "policy.cost_weights", [1.0, -1.0, 1.0], r"weights must be >= 0"),
    ("path", "policy.cost_widths", [1.0, 0.0], r"cost_widths: need one or more widths, each > 0"),
    ("path", "policy.cost_widths", [], r"cost_widths: need one or more widths"),
    ("path", "policy.cost_widths", [1.0, [1.0, 0.1]], r"cost_widths: width 1: expected 3 numbers \(one per state\), got 2"),
    ("path", "policy.cost_widths", [1.0, [1.0, 0.0, 1.0]], r"cost_widths: need one or more widths, each > 0"),
    ("waypoint", "policy.action_min", [0.0, 0.5, -0.3], r"elevator_rad: need action_min < action_max"),
    ("waypoint", "policy.action_max", [3500.0, 0.3, 0.3], r"propeller_rpm limits"),
    ("waypoint", "policy.actions", ["propeller_rpm", "rudder_rad", "rudder_rad"], r"names repeat"),
    ("waypoint", "policy.sparse_gp_limit", 1000.5, r"sparse_gp_limit: expected an integer"),
    ("waypoint", "policy.inducing_points", 0, r"inducing_points: must be >= 1"),
    ("waypoint", "policy.policy_kind", "mlp", r"policy_kind: must be one of rbf, linear"),
    ("waypoint", "policy.bias_limit_deg", 120.0, r"bias_limit_deg: each limit must lie in 0..90"),
    ("waypoint", "policy.bias_limit_deg", [90.0, -1.0, 0.0], r"bias_limit_deg: each limit must lie in 0..90"),
    ("waypoint", "policy.bias_limit_deg", [90.0, 0.0], r"bias_limit_deg: expected a number or 3 entries"),
    ("waypoint", "policy.bias_limit_deg", [[10.0, 0.0], 90.0, 0.0], r"bias_limit_deg: each \[low, high\] must"),
    ("waypoint", "policy.bias_limit_deg", [[0.0, 95.0], 90.0, 0.0], r"bias_limit_deg: each \[low, high\] must"),
    ("waypoint", "policy.bias_limit_deg", [[0.0, 1.0, 2.0], 90.0, 0.0], r"bias_limit_deg: expected a number or 3 entries"),
    ("waypoint", "policy.policy_squash", "tanh", r"policy_squash: must be one of sin, sat, sin_clip"),
    ("waypoint", "policy.channels", {"thrust": ["e_u"]}, r"channels: unknown action 'thrust'"),
    ("waypoint", "policy.channels", {"rudder_rad": ["e_chi"]}, r"channels: rudder_rad: unknown input\(s\) 'e_chi'"),
    ("waypoint", "policy.channels", {"rudder_rad": []}, r"channels: rudder_rad: expected a non-empty list"),
    ("waypoint", "policy.channels", {"rudder_rad": ["+e_chi"]}, r"channels: rudder_rad: unknown input\(s\) '\+e_chi'"),
    ("waypoint", "policy.channels", {"rudder_rad": ["+e_psi", "-e_psi"]}, r"channels: rudder_rad: an input is named twice"),
    ("waypoint", "policy.policy_kind", "rbf", r"channels .* need policy_kind"),
    ("depth", "policy.input_bounds", {"depth": 1.0}, r"input_bounds: unknown input 'depth'"),
    ("depth", "policy.input_bounds", {"e_z": 0.0}, r"input_bounds: e_z: the bound must be a positive number"),
    ("depth", "policy.input_bounds", {"e_z": "one"}, r"input_bounds\.e_z: expected a number"),
    ("depth", "policy.input_bounds", [1.0], r"input_bounds: expected a table of input name = bound"),
    ("depth", "policy.navigation_error", {"depth": [0.03, 1.0]}, r"navigation_error: unknown input 'depth'"),
    ("depth", "policy.navigation_error", {"e_z": [0.03]}, r"navigation_error: e_z: expected \[sd, correlation time s\]"),
    ("depth", "policy.navigation_error", {"e_z": [0.03, 0.0]}, r"navigation_error: e_z: expected .* both positive"),
    ("depth", "policy.navigation_error", [0.03, 1.0], r"navigation_error: expected a table"),
    ("depth", "training.exploration", "teleop", r"exploration: must be one of random, pid"),
    ("depth", "training.limit_penalty", -1.0, r"limit_penalty: must be >= 0"),
    ("depth", "training.warm_start", "first", r"warm_start: must be one of last, best"),
    ("waypoint", "training.policy_init", 1, r"policy_init: expected a string"),
    ("path", "training.breach_threshold", "high", r"breach_threshold: expected a number"),
    ("depth", "training.revive_saturated", "yes", r"revive_saturated: expected true or false"),
    ("waypoint", "envelope.geofence_min_m", [200.0, -50.0, -1.0], r"geofence_min_m: must be below"),
    ("waypoint", "controller.fin_limit_deg", 35.0, r"fin_limit_deg: exceeds the protocol's 30 deg"),
    ("waypoint", "controller.loops.speed.out_min", 4000.0,
     r"\[controller\.loops\.speed\]: PID needs out_min < out_max"),
    ("waypoint", "controller.loops.heading.kp", -1.0, r"\[controller\.loops\.heading\]: PID kp must be"),
    ("waypoint", "controller.loops.pitch", _DELETE, r"needs loop\(s\) pitch"),
    ("waypoint", "controller.loops.speed.kq", 1.0, r"\[controller\.loops\.speed\]: unknown key\(s\) kq"),
    ("waypoint", "controller.actuators.n_uudr_nm_per_rad", 7.51, r"Nuudr and Muuds must be < 0"),
    ("depth", "controller.loops.depth", _DELETE, r"needs loop\(s\) depth"),
    ("depth", "guidance.hold_depth_m", 30.0, r"hold_depth_m 30.0 outside"),
    ("path", "los.delta_y_m", -1.0, r"\[los\]\.delta_y_m: must be > 0"),
    ("path", "los.steering", "sigmoid", r"steering: must be one of atan, tanh"),
    ("path", "path.type", "spiral", r"\[path\]\.type: must be one of helix"),
    ("path", "path.radius_m", _DELETE, r"\[path\]: missing required key 'radius_m'"),
    ("path", "path.duration_s", 500.0, r"\[path\]\.duration_s exceeds"),
    ("path", "guidance", {"targets_m": [[1.0, 1.0, 1.0]]}, r"unknown key\(s\) guidance"),
    ("path", "training.targets_m", [[1.0, 1.0, 1.0]], r"\[training\]: unknown key\(s\) targets_m"),
]


@pytest.mark.parametrize(("name", "key", "value", "message"), BROKEN, ids=[f"{b[0]}:{b[1]}" for b in BROKEN])
def test_broken_scenarios_raise_clear_errors(name: str, key: str, value: Any, message: str) -> None:
    d = data(name)
    _set(d, key, value)
    with pytest.raises(ScenarioError, match=message) as info:
        scenario_from_dict(d, source=f"{name}-broken.toml")
    assert str(info.value).startswith(f"{name}-broken.toml: ")


def test_bias_limits_read_as_intervals_per_action() -> None:
    d = data("waypoint")
    _set(d, "policy.bias_limit_deg", [[0.0, 90.0], 45.0, 0.0])
    sc = scenario_from_dict(d, source="one-sided.toml")
    assert np.allclose(sc.policy.bias_limit_rad, [(0.0, math.pi / 2), (-math.pi / 4, math.pi / 4), (0.0, 0.0)])
    _set(d, "policy.bias_limit_deg", 30.0)
    assert np.allclose(scenario_from_dict(d, source="one.toml").policy.bias_limit_rad, [(-math.pi / 6, math.pi / 6)] * 3)


def test_broken_files(tmp_path: Path) -> None:
    bad_syntax = tmp_path / "bad.toml"
    bad_syntax.write_text(shipped("waypoint").replace("[guidance]", "[guidance"))
    with pytest.raises(ScenarioError, match=r"bad\.toml: invalid TOML"):
        load_scenario(bad_syntax)
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ScenarioError, match=r"unknown scenario 'wayp'.*shipped: depth, depth3, path, waypoint"):
        load_scenario("wayp")
    with pytest.raises(ScenarioError, match="phase"):
        load_scenario("waypoint").targets("eval")
