"""The CAN profile: DBC through cantools, E2E CRC and counters, every Telemetry field round-trips."""

from __future__ import annotations

import math

import can
import pytest
from cantools.autosar import apply_profile2_crc, check_profile2_crc
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_iface import ActuatorCommand, ArmState, FrameError, MessageError, Telemetry, VehicleStatus
from firmware_iface.limits import MAX_FIN_ANGLE_RAD
from firmware_iface.messages import TELEMETRY_FIELDS
from firmware_iface.transports.can_codec import (
    CanCodec,
    StatusAssembler,
    TelemetryAssembler,
    counter_delta,
    database,
    profile2_crc,
)
from tests.links.strategies import commands, same_reading, telemetry

CODEC = CanCodec()
_RESOLUTION = {"north_m": 0.5e-3, "east_m": 0.5e-3, "depth_m": 0.5e-4, "propeller_rpm": 0.05}


def test_dbc_defines_the_frames_with_units_and_ranges() -> None:
    db = database()
    names = {m.name for m in db.messages}
    assert {"MLY_ACT_CMD", "MLY_ACT_FB", "MLY_TEL_TIME", "MLY_VEHICLE_HB", "MLY_ARM_REQ", "MLY_ARM_ACK"} <= names
    cmd = db.get_message_by_name("MLY_ACT_CMD")
    assert cmd.get_signal_by_name("PropellerRpm").unit == "rpm"
    assert cmd.get_signal_by_name("PropellerRpm").maximum == 3000
    assert cmd.get_signal_by_name("Rudder").unit == "rad"
    assert cmd.get_signal_by_name("Rudder").maximum == pytest.approx(MAX_FIN_ANGLE_RAD, abs=1e-4)
    assert all(m.length == 8 for m in db.messages)


@settings(max_examples=150, deadline=None)
@given(telemetry())
def test_every_telemetry_field_round_trips(tel: Telemetry) -> None:
    assembler = TelemetryAssembler(CODEC)
    out = [assembler.feed(*CODEC.decode(f)) for f in CODEC.telemetry_frames(tel, counter=5)]
    got = out[-1]
    assert got is not None and all(o is None for o in out[:-1])
    assert abs(got.time_s - tel.time_s) <= 0.5e-6 + 1e-9 * tel.time_s
    for name in TELEMETRY_FIELDS[1:]:
        tol = _RESOLUTION.get(name, 0.5e-4) + 1e-9
        assert same_reading(getattr(tel, name), getattr(got, name), tol), name


def test_reading_outside_the_signal_range_is_saturated_not_lost() -> None:
    tel = Telemetry(1.0, u_m_s=5.0, v_m_s=-5.0, w_m_s=0.0)
    frames = CODEC.telemetry_frames(tel, counter=1)
    assembler = TelemetryAssembler(CODEC)
    got = [assembler.feed(*CODEC.decode(f)) for f in frames][-1]
    assert got is not None and got.u_m_s == pytest.approx(3.2767) and got.v_m_s == pytest.approx(-3.2768)
    _, end = CODEC.decode(frames[-1])
    assert end["Saturated"] != 0


@settings(max_examples=150, deadline=None)
@given(commands)
def test_command_round_trips(cmd: ActuatorCommand) -> None:
    name, signals = CODEC.decode(CODEC.command_frame(cmd, counter=3))
    assert name == "MLY_ACT_CMD" and signals["Counter"] == 3
    back = CODEC.decode_command(signals)
    assert back.propeller_rpm == pytest.approx(cmd.propeller_rpm, abs=0.05 + 1e-9)  # half the 0.1 rpm step
    assert back.rudder_rad == pytest.approx(cmd.rudder_rad, abs=0.5e-4 + 1e-9)
    assert back.elevator_rad == pytest.approx(cmd.elevator_rad, abs=0.5e-4 + 1e-9)


def test_any_flipped_bit_is_caught_by_the_crc() -> None:
    frame = CODEC.command_frame(ActuatorCommand(1500.0, 0.1, -0.1), counter=1)
    for byte in range(8):
        for bit in range(8):
            data = bytearray(frame.data)
            data[byte] ^= 1 << bit
            bad = can.Message(arbitration_id=frame.arbitration_id, data=data, is_extended_id=False)
            with pytest.raises(FrameError):
                CODEC.decode(bad)


@given(st.binary(min_size=8, max_size=8), st.integers(0, 255))
def test_the_fast_crc_is_cantools_e2e_profile_2(payload: bytes, data_id: int) -> None:
    # fastcrc computes the CRC on the hot path; cantools' AUTOSAR E2E is the definition.
    protected = apply_profile2_crc(payload, data_id)
    assert protected is not None
    assert profile2_crc(payload, data_id) == protected[0]
    frame = CODEC.command_frame(ActuatorCommand(1500.0, 0.1, -0.1), counter=data_id & 0xF)
    assert check_profile2_crc(bytes(frame.data), frame.arbitration_id & 0xFF)


def test_a_frame_moved_to_another_id_fails_its_crc() -> None:
    # The data ID (frame id) is in the CRC: a payload replayed under another id is caught.
    frame = CODEC.command_frame(ActuatorCommand(1500.0, 0.1, -0.1), counter=1)
    moved = can.Message(arbitration_id=CODEC.frame_id("MLY_ACT_FB"), data=frame.data, is_extended_id=False)
    with pytest.raises(FrameError, match="CRC"):
        CODEC.decode(moved)


@pytest.mark.parametrize("data", [b"", b"\x00" * 7, b"\x00" * 9])
def test_wrong_length_is_a_frame_error(data: bytes) -> None:
    with pytest.raises(FrameError):
        CODEC.decode(can.Message(arbitration_id=CODEC.frame_id("MLY_ACT_CMD"), data=data, is_extended_id=False))


def test_encoding_out_of_dbc_range_is_refused() -> None:
    with pytest.raises(MessageError):
        CODEC.encode("MLY_ACT_CMD", {"PropellerRpm": 3100.0, "Rudder": 0.0, "Elevator": 0.0}, 0)


def test_snapshot_frames_from_different_counters_are_dropped() -> None:
    a = CODEC.telemetry_frames(Telemetry(1.0, depth_m=1.0, yaw_rad=0.1, pitch_rad=0.0, roll_rad=0.0), counter=1)
    b = CODEC.telemetry_frames(Telemetry(1.1, depth_m=1.1, yaw_rad=0.1, pitch_rad=0.0, roll_rad=0.0), counter=2)
    assembler = TelemetryAssembler(CODEC)
    assembler.feed(*CODEC.decode(a[0]))
    with pytest.raises(FrameError):
        assembler.feed(*CODEC.decode(b[1]))
    # the next whole snapshot still comes through
    assert [assembler.feed(*CODEC.decode(f)) for f in b][-1] is not None


def test_repeated_snapshot_counter_is_stale() -> None:
    assembler = TelemetryAssembler(CODEC)
    for f in CODEC.telemetry_frames(Telemetry(1.0), counter=7):
        assembler.feed(*CODEC.decode(f))
    with pytest.raises(FrameError, match="stale"):
        assembler.feed(*CODEC.decode(CODEC.telemetry_frames(Telemetry(1.05), counter=7)[0]))


def test_counter_delta_wraps() -> None:
    assert counter_delta(0, 15) == 1
    assert counter_delta(3, 3) == 0
    assert counter_delta(2, 5) == 13


def test_status_round_trips_with_faults() -> None:
    status = VehicleStatus(42.123, ArmState.ARMED, True, 17, ("nan:depth", "stuck:rudder", "delay:telemetry"))
    assembler = StatusAssembler(CODEC)
    back = [assembler.feed(*CODEC.decode(f)) for f in CODEC.status_frames(status, counter=2)][-1]
    assert back is not None
    assert back.armed and back.deadman and back.rejected_commands == 17
    assert back.faults == status.faults
    assert math.isclose(back.time_s, 42.123, abs_tol=1e-3)
