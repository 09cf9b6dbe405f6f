"""Envelope configuration: a bad or inconsistent file is a clear error and nothing is armed."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import pytest
from click.testing import CliRunner

from hil.cli import main
from hil.navstate import NavState
from hil.safety.config import EnvelopeConfigError, load_envelope, tightened_by
from hil.safety.envelope import SafetyEnvelope, inside_polygon
from hil.scenario import load_scenario


def _default() -> str:
    return resources.files("hil.data").joinpath("envelope.toml").read_text()


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda t: t.replace("soft_max_m = 15.0", "soft_max_m = 25.0"), "soft"),
        (lambda t: t.replace("max_pitch_deg = 45.0", "max_pitch_deg = 95.0"), "90 deg"),
        (lambda t: t.replace("max_pitch_deg = 45.0", 'max_pitch_deg = "steep"'), "number"),
        (lambda t: t.replace("north_max_m = 200.0", "north_max_m = -300.0"), "min < max"),
        (lambda t: t.replace("north_min_m = -200.0", "polygon_ne = [[0, 0], [1, 1]]"), "both"),
        (lambda t: t.replace("[safe]", "[safety]"), "section"),
        (lambda t: t.replace("hold_s = 5.0", "hold_s = 5.0\nhold_min = 3"), "unknown keys"),
        (lambda t: t.replace("stale_after_s = 1.0", "stale_after_s = 0.0"), "positive"),
        (lambda t: t.replace("elevator_deg = -15.0", "elevator_deg = -40.0"), "fin clamp"),
        # A clamp past the wire's 30 deg: the safe state (and recovery's full nose up) cannot be sent.
        (lambda t: t.replace("max_fin_deg = 15.0", "max_fin_deg = 40.0").replace("elevator_deg = -15.0",
                                                                              "elevator_deg = -40.0"), "wire"),
        (lambda t: t.replace("max_fin_deg = 15.0", "max_fin_deg = 31.0"), "wire"),
        (lambda t: t.replace("max_rpm = 3000.0", "max_rpm = 3500.0"), "wire"),
        (lambda t: t.replace("elevator_deg = -15.0", "elevator_deg = 15.0"), "nose up"),
        (lambda t: t.replace("elevator_deg = -15.0", "elevator_deg = 0.0"), "nose up"),
        (lambda t: t.replace("schema_version = 1", ""), "schema_version"),
        (lambda t: t + "\n[[[", "TOML"),
    ],
)
def test_broken_envelope_files(tmp_path: Path, edit, words: str) -> None:
    path = tmp_path / "env.toml"
    path.write_text(edit(_default()))
    with pytest.raises(EnvelopeConfigError, match=words):
        load_envelope(path)


def test_dive_with_a_broken_envelope_is_refused_before_arming(tmp_path: Path) -> None:
    path = tmp_path / "env.toml"
    path.write_text(_default().replace("hard_max_m = 20.0", "hard_max_m = 10.0"))
    result = CliRunner().invoke(main, ["dive", "--controller", "constant", "--command", "1000,0,0",
                                       "--envelope", str(path), "--log-dir", str(tmp_path / "logs")])
    assert result.exit_code != 0
    assert "EnvelopeConfigError" in result.output and "soft" in result.output
    assert not (tmp_path / "logs").exists(), "no dive was started, so no log"


@pytest.mark.parametrize(("fin", "elevator"), [("40.0", "-40.0"), ("15.0", "15.0")])
def test_a_dive_whose_safe_state_is_impossible_or_nose_down_is_never_armed(tmp_path: Path, fin: str, elevator: str) -> None:
    path = tmp_path / "env.toml"
    path.write_text(_default().replace("max_fin_deg = 15.0", f"max_fin_deg = {fin}")
                    .replace("elevator_deg = -15.0", f"elevator_deg = {elevator}"))
    result = CliRunner().invoke(main, ["dive", "--controller", "constant", "--command", "1000,0,0", "--duration", "2",
                                       "--envelope", str(path), "--log-dir", str(tmp_path / "logs")])
    assert result.exit_code != 0
    assert [line for line in result.output.splitlines() if line.startswith("Error:") and "EnvelopeConfigError" in line]
    assert not (tmp_path / "logs").exists(), "no dive was started, so no log"


def test_the_widest_envelope_the_wire_allows_still_ends_in_its_safe_state(tmp_path: Path) -> None:
    from tests.episode.harness import dive

    env = load_envelope().with_limits(max_fin_rad=math.radians(30), safe_elevator_rad=-math.radians(30),
                                      safe_hold_s=0.5)
    result = dive(tmp_path, env=env, duration_s=1.0).result
    assert result.safe_commanded


def test_polygon_geofence() -> None:
    poly = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (5.0, 2.0), (0.0, 10.0))  # a notched pentagon
    assert inside_polygon(1.0, 1.0, poly)
    assert not inside_polygon(5.0, 8.0, poly), "inside the notch is outside the fence"
    assert not inside_polygon(-1.0, 1.0, poly)
    env = SafetyEnvelope(load_envelope().with_limits(geofence_polygon_ne=poly))
    env.start(0.0, NavState(1, 1, 2, *[0.0] * 9))
    events = env.check_state(1.0, NavState(5, 8, 2, *[0.0] * 9))
    assert [e.limit for e in events] == ["geofence"]


def test_heading_change_counts_through_the_wrap() -> None:
    env = SafetyEnvelope(load_envelope().with_limits(max_heading_change_rad=math.radians(90)))
    env.start(0.0, NavState(*[0.0] * 5, math.radians(170), *[0.0] * 6))
    # 170 -> -170 deg is a 20 deg turn, not 340.
    assert env.check_state(1.0, NavState(*[0.0] * 5, math.radians(-170), *[0.0] * 6)) == []
    out = env.check_state(2.0, NavState(*[0.0] * 5, math.radians(-95), *[0.0] * 6))
    assert [e.limit for e in out] == ["heading"]


def test_scenario_only_tightens_the_envelope() -> None:
    base = load_envelope()
    sc = load_scenario("depth")
    env = tightened_by(base, sc.envelope)
    assert env.hard_max_depth_m <= base.hard_max_depth_m and env.hard_max_depth_m <= sc.envelope.max_depth_m
    assert env.soft_max_depth_m < env.hard_max_depth_m
    assert env.max_heading_change_rad <= math.radians(180) + 1e-9
