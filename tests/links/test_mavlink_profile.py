"""The MAVLink profile codec: every Telemetry field round-trips, commands and status too."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from firmware_iface import ActuatorCommand, ArmState, FrameError, MessageError, Telemetry, VehicleStatus
from firmware_iface.messages import TELEMETRY_FIELDS
from firmware_iface.transports import mavlink_profile as profile
from tests.links.strategies import commands, same_reading, telemetry


def _wire(msgs: list[mavlink2.MAVLink_message]) -> list[mavlink2.MAVLink_message]:
    """Pack with one MAVLink 2 instance, parse with another: the real bytes in between."""
    tx = mavlink2.MAVLink(None, profile.VEHICLE_SYSTEM_ID, profile.VEHICLE_COMPONENT_ID)
    rx = mavlink2.MAVLink(None, profile.BRIDGE_SYSTEM_ID, profile.BRIDGE_COMPONENT_ID)
    data = b"".join(m.pack(tx) for m in msgs)
    return rx.parse_buffer(data) or []


def _float32_tol(value: float | None) -> float:
    return 0.0 if value is None or not math.isfinite(value) else 1e-6 * max(1.0, abs(value))


@settings(max_examples=120, deadline=None)
@given(telemetry())
def test_every_telemetry_field_round_trips(tel: Telemetry) -> None:
    assembler = profile.TelemetryAssembler()
    out = [assembler.feed(m) for m in _wire(profile.encode_telemetry(tel))]
    assert all(o is None for o in out[:-1])
    got = out[-1]
    assert got is not None
    assert abs(got.time_s - tel.time_s) <= 0.5e-6
    for name in TELEMETRY_FIELDS[1:]:
        sent, back = getattr(tel, name), getattr(got, name)
        tol = _float32_tol(sent) * (2.0 if name == "depth_m" else 1.0)
        assert same_reading(sent, back, tol), (name, sent, back)


def test_stock_messages_carry_the_readings() -> None:
    tel = Telemetry(1.5, depth_m=10.0, roll_rad=0.1, pitch_rad=0.2, yaw_rad=0.3, u_m_s=1.0, v_m_s=0.0, w_m_s=0.0,
                    north_m=5.0, east_m=6.0, propeller_rpm=1200.0, rudder_rad=0.0, elevator_rad=0.0)
    by_type = {m.get_type(): m for m in _wire(profile.encode_telemetry(tel))}
    assert set(by_type) >= {"ATTITUDE", "SCALED_PRESSURE", "LOCAL_POSITION_NED", "ODOMETRY", "ACTUATOR_OUTPUT_STATUS"}
    assert by_type["SCALED_PRESSURE"].press_abs == pytest.approx(1013.25 + 10.0 * profile.HPA_PER_M, rel=1e-6)
    assert by_type["ATTITUDE"].pitch == pytest.approx(0.2)
    # LOCAL_POSITION_NED carries the DVL velocity rotated to NED, for ground stations.
    lp = by_type["LOCAL_POSITION_NED"]
    assert lp.z == pytest.approx(10.0)
    assert math.hypot(lp.vx, lp.vy, lp.vz) == pytest.approx(1.0, rel=1e-6)
    assert by_type["ODOMETRY"].child_frame_id == mavlink2.MAV_FRAME_BODY_FRD


@settings(max_examples=200, deadline=None)
@given(commands)
def test_command_round_trips(cmd: ActuatorCommand) -> None:
    (msg,) = _wire([profile.encode_command(cmd)])
    back = profile.decode_command(msg)
    assert back.propeller_rpm == pytest.approx(cmd.propeller_rpm, abs=1e-3)
    assert back.rudder_rad == pytest.approx(cmd.rudder_rad, abs=1e-7)
    assert back.elevator_rad == pytest.approx(cmd.elevator_rad, abs=1e-7)
    assert back.time_s == pytest.approx(cmd.time_s, abs=1e-6)


@pytest.mark.parametrize("controls", [
    [0, 0, 0, 1.01, 0, 0, 0, 0], [0, -1.2, 0, 0.5, 0, 0, 0, 0], [0, 0, math.nan, 0.5, 0, 0, 0, 0],
    [0, 0, 0, -0.1, 0, 0, 0, 0], [0, 0, math.inf, 0, 0, 0, 0, 0],
])
def test_out_of_range_command_is_refused(controls: list[float]) -> None:
    msg = mavlink2.MAVLink_set_actuator_control_target_message(0, 0, 1, 1, controls)
    with pytest.raises(MessageError):
        profile.decode_command(msg)


@settings(max_examples=100, deadline=None)
@given(st.booleans(), st.booleans(), st.integers(0, 70000),
       st.lists(st.sampled_from(["nan:depth", "stuck:rudder", "dropout:telemetry", "delay:telemetry"]),
                max_size=4, unique=True))
def test_status_round_trips(armed: bool, deadman: bool, rejected: int, faults: list[str]) -> None:
    status = VehicleStatus(12.5, ArmState.ARMED if armed else ArmState.DISARMED, deadman, rejected, tuple(faults))
    msgs = _wire(profile.encode_status(status))
    assert msgs[-1].get_type() == "HEARTBEAT" and msgs[-1].type == mavlink2.MAV_TYPE_SUBMARINE
    assembler = profile.StatusAssembler()
    back = [assembler.feed(m) for m in msgs][-1]
    assert back == VehicleStatus(12.5, status.arm_state, deadman, min(rejected, 65535), tuple(faults))


def test_burst_with_a_lost_part_or_mixed_stamps_is_dropped_whole() -> None:
    full = Telemetry(2.0, depth_m=1.0, roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0)
    burst = _wire(profile.encode_telemetry(full))
    missing_attitude = [m for m in burst if m.get_type() != "ATTITUDE"]
    assembler = profile.TelemetryAssembler()
    with pytest.raises(FrameError):
        for m in missing_attitude:
            assembler.feed(m)
    # A burst whose start was lost, then a good one: the good one still comes through.
    later = _wire(profile.encode_telemetry(Telemetry(3.0, depth_m=2.0)))
    with pytest.raises(FrameError):
        assembler.feed(burst[1])
    assert [assembler.feed(m) for m in later][-1] == Telemetry(3.0, depth_m=pytest.approx(2.0))


def test_stale_snapshot_is_dropped() -> None:
    assembler = profile.TelemetryAssembler()
    for m in _wire(profile.encode_telemetry(Telemetry(5.0))):
        assembler.feed(m)
    with pytest.raises(FrameError, match="stale"):
        for m in _wire(profile.encode_telemetry(Telemetry(4.0))):
            assembler.feed(m)


def test_negative_time_cannot_be_sent() -> None:
    with pytest.raises(MessageError):
        profile.encode_telemetry(Telemetry(-1.0))


def test_bridge_heartbeat_is_not_a_ground_station() -> None:
    hb = profile.bridge_heartbeat()
    assert hb.type == mavlink2.MAV_TYPE_ONBOARD_CONTROLLER
    assert profile.BRIDGE_SYSTEM_ID != 255
