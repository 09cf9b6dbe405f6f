"""Effort-to-actuator map: thrust law, fin signs, clipping."""

from __future__ import annotations

import math

import pytest

from hil.control import ActuatorMap, ControllerConfigError


def test_thrust_law_round_trip_and_limits() -> None:
    amap = ActuatorMap()
    assert amap.thrust_for_rpm(3000.0) == pytest.approx(4.5e-3 * 50.0**2)  # 11.25 N
    assert amap.rpm_for_thrust(amap.thrust_for_rpm(1800.0)) == pytest.approx(1800.0)
    assert amap.rpm_for_thrust(-5.0) == 0.0  # no reverse
    assert amap.rpm_for_thrust(100.0) == 3000.0


def test_fin_signs_follow_the_firmware_conventions() -> None:
    amap = ActuatorMap()
    # Positive yaw moment turns the nose to starboard: needs negative rudder.
    assert amap.rudder_for_yaw_moment(1.0, 1.0) == pytest.approx(1.0 / -7.51)
    # Positive pitch moment lifts the nose: needs negative elevator (positive dives).
    assert amap.elevator_for_pitch_moment(1.0, 1.0) == pytest.approx(1.0 / -7.738)
    assert amap.elevator_for_pitch_moment(-1.0, 2.0) > 0


def test_fin_clipping_and_low_speed_floor() -> None:
    amap = ActuatorMap(fin_limit_rad=math.radians(20.0), min_fin_speed_m_s=0.5)
    assert amap.rudder_for_yaw_moment(100.0, 1.0) == pytest.approx(-math.radians(20.0))
    # At u = 0 the floor (0.5 m/s) is used, not a division by zero.
    assert amap.rudder_for_yaw_moment(0.1, 0.0) == pytest.approx(0.1 / (-7.51 * 0.25))
    cmd = amap.command(5000.0, 1.0, -1.0, time_s=2.0)
    assert (cmd.propeller_rpm, cmd.rudder_rad, cmd.elevator_rad, cmd.time_s) == pytest.approx(
        (3000.0, math.radians(20.0), -math.radians(20.0), 2.0)
    )


def test_command_from_efforts() -> None:
    cmd = ActuatorMap().command_from_efforts(11.25, 0.5, -0.5, 1.0)
    assert cmd.propeller_rpm == pytest.approx(3000.0)
    assert cmd.elevator_rad < 0 < cmd.rudder_rad


@pytest.mark.parametrize(
    "kwargs",
    [{"n_uudr_nm_per_rad": 7.51}, {"kt_n_per_rps2": 0.0}, {"fin_limit_rad": math.radians(31.0)}, {"max_rpm": 4000.0}],
)
def test_bad_maps_raise(kwargs: dict) -> None:
    with pytest.raises(ControllerConfigError):
        ActuatorMap(**kwargs)
