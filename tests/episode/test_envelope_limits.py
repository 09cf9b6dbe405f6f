"""Every envelope limit, breached for real in the SIL plant: abort within one control period,
the vehicle in the safe state, and the event in the log."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from firmware_iface.messages import ActuatorCommand
from hil.episode.states import Outcome
from tests.episode.harness import Dive, dive, envelope

RATE_HZ = 10.0
PERIOD = 1.0 / RATE_HZ
DIVE = ActuatorCommand(3000, 0.0, math.radians(15))
TURN = ActuatorCommand(3000, math.radians(15), 0.0)


def _assert_safe_end(d: Dive, limit: str) -> None:
    r = d.result
    assert r.outcome is Outcome.ABORTED and r.abort is not None and r.abort.limit == limit, r.reason
    assert r.safe_commanded
    fw = d.link.firmware
    assert not fw.armed, "disarmed at the end"
    assert fw.plant.propeller.command_rpm == 0.0
    names = d.event_names()
    assert f"envelope.{limit}" in names
    assert names.index("safe.commanded") > names.index(f"envelope.{limit}")
    assert "episode.aborted" in names and "vehicle.disarmed" in names
    # The safe command went out right after the abort: the applied commands end with it.
    applied = d.log.commands_applied
    last_rpm = applied["propeller_rpm"][applied["t_s"] >= r.abort.t_s]
    assert np.all(last_rpm == 0.0)


STATE_LIMITS = [
    # limit, command, envelope changes, truth column, predicate on the true state
    ("depth.hard", DIVE, dict(soft_max_depth_m=4.9, hard_max_depth_m=5.0, max_pitch_rad=math.radians(80)), 3, lambda z: z > 5.0),
    ("attitude.pitch", DIVE, dict(max_pitch_rad=math.radians(30)), 5, lambda th: np.abs(th) > math.radians(30)),
    ("attitude.roll", TURN, dict(max_roll_rad=math.radians(4)), 4, lambda ph: np.abs(ph) > math.radians(4)),
    ("heading", TURN, dict(max_heading_change_rad=math.radians(90), max_pitch_rad=math.radians(80)), 6,
     lambda psi: np.abs(psi) > math.radians(90)),
    ("geofence", ActuatorCommand(3000, 0, 0), dict(geofence_polygon_ne=((-5.0, -5.0), (3.0, -5.0), (3.0, 5.0), (-5.0, 5.0))), 1,
     lambda x: x > 3.0),
]


@pytest.mark.parametrize(("limit", "command", "changes", "column", "breached"), STATE_LIMITS, ids=[s[0] for s in STATE_LIMITS])
def test_state_limit_aborts_within_one_period(tmp_path: Path, limit, command, changes, column, breached) -> None:
    d = dive(tmp_path, command=command, env=envelope(**changes), rate_hz=RATE_HZ)
    _assert_safe_end(d, limit)
    breach_t = d.first_time(column, breached)
    assert math.isfinite(breach_t)
    # The filter's prediction can see a breach a tick early: early is fine, late by over a period is not.
    assert -PERIOD - 1e-6 <= d.result.abort.t_s - breach_t <= PERIOD + 1e-6, (breach_t, d.result.abort.t_s)


def test_duration_limit(tmp_path: Path) -> None:
    d = dive(tmp_path, command=ActuatorCommand(1500, 0, 0), env=envelope(max_duration_s=3.0), duration_s=60)
    _assert_safe_end(d, "duration")
    assert 3.0 < d.result.abort.t_s <= 3.0 + PERIOD + 1e-6


TELEMETRY_FAULTS = [
    # limit, fault, when the breach becomes one (s)
    ("telemetry.non_finite", "nan:depth@2", 2.0),
    ("telemetry.non_finite", "nan:rates@2", 2.0),
    ("telemetry.out_of_range", "offset:depth=500@2", 2.0),
    ("telemetry.out_of_range", "offset:rates=20@2", 2.0),
    ("telemetry.stale", "dropout:telemetry@2", 3.0),  # stale_after_s = 1 s
    ("telemetry.stale", "delay:telemetry=2@2", 3.0),  # arrives, but 2 s late by its own stamps
]


@pytest.mark.parametrize(("limit", "fault", "breach_t"), TELEMETRY_FAULTS, ids=[f[1] for f in TELEMETRY_FAULTS])
def test_bad_telemetry_aborts_within_one_period(tmp_path: Path, limit: str, fault: str, breach_t: float) -> None:
    d = dive(tmp_path, command=ActuatorCommand(2000, 0, 0), faults=(fault,), env=envelope(max_pitch_rad=math.radians(80)))
    _assert_safe_end(d, limit)
    assert breach_t - 1e-6 <= d.result.abort.t_s <= breach_t + PERIOD + 1e-6


def test_constant_full_dive_never_passes_hard_limit_by_more_than_margin(tmp_path: Path) -> None:
    # README "Safety envelope": documented overshoot margin 0.25 m past the hard depth limit, with
    # the default 3 s look-ahead recovery; the worst case is a soft limit just above the hard one.
    margin = 0.25
    for soft in (4.0, 4.9):
        d = dive(tmp_path, command=DIVE, env=envelope(soft_max_depth_m=soft, hard_max_depth_m=5.0,
                                                      max_pitch_rad=math.radians(80)), duration_s=60)
        assert d.truth[:, 3].max() < 5.0 + margin, soft
        assert any(e.action == "recover" for e in d.result.events)
    assert d.truth[:, 3].max() > 4.5, "the dive did go deep: the envelope held it"


def test_commands_are_clamped_and_rate_limited(tmp_path: Path) -> None:
    env = envelope(max_fin_rad=math.radians(10), safe_elevator_rad=-math.radians(10), max_rpm_rate=1000.0, max_fin_rate_rad_s=math.radians(20),
                   max_pitch_rad=math.radians(80), max_heading_change_rad=math.radians(170))
    d = dive(tmp_path, command=ActuatorCommand(3000, math.radians(25), 0.0), env=env, duration_s=5.0)
    applied, requested = d.log.commands_applied, d.log.commands_requested
    assert np.all(requested["rudder_rad"] == pytest.approx(math.radians(25)))
    assert applied["rudder_rad"].max() <= math.radians(10) + 1e-12
    steps = np.diff(applied["propeller_rpm"][: len(requested["t_s"])])
    assert steps.max() <= 1000.0 * PERIOD + 1e-9
    assert applied["propeller_rpm"][0] <= 1000.0 * PERIOD + 1e-9, "from the disarmed neutral"
    limits = {e.limit for e in d.result.events}
    assert {"command.clamp", "command.rate"} <= limits
    assert d.event_names().count("envelope.command.clamp") == 1, "logged when clamping starts, not every tick"


def test_start_outside_the_envelope_fails_preflight_and_never_arms(tmp_path: Path) -> None:
    d = dive(tmp_path, env=envelope(soft_max_depth_m=4.0, hard_max_depth_m=5.0), eta0=(0, 0, 7, 0, 0, 0))
    assert d.result.outcome is Outcome.PREFLIGHT_FAILED
    assert "outside the envelope" in d.result.reason
    assert d.link.firmware.applied_commands == 0 and not d.link.firmware.armed
    assert "vehicle.armed" not in d.event_names()


def test_a_noisy_dive_runs_its_full_duration(tmp_path: Path) -> None:
    d = dive(tmp_path, command=ActuatorCommand(1500, 0, 0), noise=0.005, duration_s=10.0,
             env=envelope(max_pitch_rad=math.radians(80)))
    assert d.result.outcome is Outcome.TIMED_OUT, d.result.reason
    assert d.result.ticks == 100
    states = [e.values.get("to") for e in d.log.events if e.name == "episode.state"]
    assert states == ["preflight", "armed", "running", "ending", "safe", "done"]
