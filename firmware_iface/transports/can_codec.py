"""The MULLAYA CAN profile: frames of ``mullaya.dbc`` <-> :mod:`firmware_iface.messages`.

Every byte goes through cantools: signals are encoded and range-checked from the DBC, and the
end-to-end protection is AUTOSAR E2E profile 2 (CRC-8, polynomial 0x2F, over bytes 1..7 plus a
data ID; rolling counter in the low nibble of byte 1), as cantools defines it; the CRC itself comes
from ``fastcrc`` (compiled, about 100 times faster than cantools' pure-Python crccheck, which is the
fallback and the reference the tests hold it to). ``docs/can.md`` states the
layout. One telemetry snapshot is the frames MLY_TEL_TIME, (ATT, RATE, DVL, POS, DEPTH, ACT_FB,
each when one of its fields is present), MLY_TEL_END, all carrying the same counter.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from importlib.resources import files
from typing import Any

import can
import cantools
from cantools.autosar.end_to_end import compute_profile2_crc

from firmware_iface.errors import FrameError, MessageError
from firmware_iface.limits import MAX_FIN_ANGLE_RAD, MAX_PROPELLER_RPM
from firmware_iface.messages import TELEMETRY_FIELDS, ActuatorCommand, ArmState, Telemetry, VehicleStatus

OPTIONAL_FIELDS: tuple[str, ...] = TELEMETRY_FIELDS[1:]
"""Telemetry fields that may be None, in mask bit order (bit 0 = depth_m)."""
_BIT = {name: 1 << i for i, name in enumerate(OPTIONAL_FIELDS)}

TELEMETRY_FRAMES: dict[str, dict[str, str]] = {
    "MLY_TEL_ATT": {"Roll": "roll_rad", "Pitch": "pitch_rad", "Yaw": "yaw_rad"},
    "MLY_TEL_RATE": {"P": "p_rad_s", "Q": "q_rad_s", "R": "r_rad_s"},
    "MLY_TEL_DVL": {"U": "u_m_s", "V": "v_m_s", "W": "w_m_s"},
    "MLY_TEL_POS": {"North": "north_m", "East": "east_m"},
    "MLY_TEL_DEPTH": {"Depth": "depth_m"},
    "MLY_ACT_FB": {"PropellerRpm": "propeller_rpm", "Rudder": "rudder_rad", "Elevator": "elevator_rad"},
}
"""Snapshot frames in sending order: DBC signal -> Telemetry field."""

BRIDGE_FRAMES = frozenset({"MLY_ACT_CMD", "MLY_ARM_REQ", "MLY_BRIDGE_HB"})
VEHICLE_FRAMES = frozenset({"MLY_ARM_ACK", "MLY_VEHICLE_HB", "MLY_FAULT", "MLY_TEL_TIME", "MLY_TEL_END"}
                           | set(TELEMETRY_FRAMES))

MAX_COUNTER_DELTA = 3
"""A command counter may skip at most 2 values (lost frames); a repeat or a bigger jump is stale."""


@functools.cache
def database() -> cantools.database.can.Database:
    """The MULLAYA DBC shipped with this package."""
    text = files("firmware_iface").joinpath("mullaya.dbc").read_text()
    db = cantools.database.load_string(text, database_format="dbc")
    assert isinstance(db, cantools.database.can.Database)
    return db


def _data_id(frame_id: int) -> int:
    return frame_id & 0xFF


def _cantools_crc(payload: bytes, data_id: int) -> int:
    crc = compute_profile2_crc(payload, data_id)
    assert crc is not None  # every MULLAYA frame is 8 bytes, profile 2 needs >= 2
    return crc


try:
    from fastcrc import crc8 as _crc8

    def profile2_crc(payload: bytes, data_id: int) -> int:
        """AUTOSAR E2E profile 2 CRC of an 8-byte ``payload`` (byte 0 ignored) under ``data_id``."""
        return _crc8.autosar(payload[1:] + bytes((data_id,)))
except ImportError:  # pragma: no cover - fastcrc is a dependency; cantools' is the same CRC, slower
    profile2_crc = _cantools_crc


class CanCodec:
    """Encodes and checks MULLAYA frames; stateless apart from the DBC."""

    def __init__(self) -> None:
        self.db = database()
        self._by_name = {m.name: m for m in self.db.messages}
        self._by_id = {m.frame_id: m for m in self.db.messages}
        # Looked up per signal per frame on the telemetry path: resolve once.
        self._limits = {(m.name, sig.name): (float(sig.minimum), float(sig.maximum))
                        for m in self.db.messages for sig in m.signals
                        if sig.minimum is not None and sig.maximum is not None}

    def frame_id(self, name: str) -> int:
        """The arbitration id of frame ``name``."""
        return self._by_name[name].frame_id

    def encode(self, name: str, signals: dict[str, Any], counter: int, *, strict: bool = True) -> can.Message:
        """One protected frame; ``signals`` without CRC and Counter.

        ``strict=False`` skips cantools' range check (three times faster) for callers that have
        clipped every value to its DBC range already.

        Raises:
            MessageError: a signal is outside its DBC range (``strict``) or not a number.
        """
        msg = self._by_name[name]
        try:
            data = msg.encode({"CRC": 0, "Counter": counter & 0xF, **signals}, strict=strict)
        except (cantools.database.EncodeError, KeyError, ValueError, TypeError) as exc:
            raise MessageError(f"{name}: {exc}") from exc
        protected = bytearray(data)
        protected[0] = profile2_crc(data, _data_id(msg.frame_id))
        return can.Message(arbitration_id=msg.frame_id, data=protected, is_extended_id=False)

    def decode(self, frame: can.Message) -> tuple[str, dict[str, Any]]:
        """Name and raw-scaled signals of a MULLAYA frame.

        Raises:
            FrameError: unknown id, wrong length, or a CRC that does not match.
        """
        msg = self._by_id.get(frame.arbitration_id)
        if msg is None or frame.is_extended_id or frame.is_remote_frame or frame.is_fd:
            raise FrameError(f"not a MULLAYA frame: id 0x{frame.arbitration_id:x}")
        data = bytes(frame.data)
        if len(data) != msg.length:
            raise FrameError(f"{msg.name}: {len(data)} bytes, expected {msg.length}")
        if data[0] != profile2_crc(data, _data_id(msg.frame_id)):
            raise FrameError(f"{msg.name}: CRC mismatch")
        try:
            signals = msg.decode(data, decode_choices=False, scaling=True)
        except (cantools.database.DecodeError, ValueError) as exc:
            raise FrameError(f"{msg.name}: {exc}") from exc
        assert isinstance(signals, dict)
        return msg.name, dict(signals)

    # ----- commands ------------------------------------------------------------------------
    def command_frame(self, cmd: ActuatorCommand, counter: int) -> can.Message:
        """MLY_ACT_CMD for ``cmd`` (its time stamp is not carried)."""
        return self.encode("MLY_ACT_CMD", {"PropellerRpm": cmd.propeller_rpm, "Rudder": cmd.rudder_rad,
                                          "Elevator": cmd.elevator_rad}, counter)

    @staticmethod
    def decode_command(signals: dict[str, Any], time_s: float = 0.0) -> ActuatorCommand:
        """The command in MLY_ACT_CMD signals.

        Raises:
            MessageError: a value outside the protocol range.
        """
        # 30 deg is not a multiple of the 1e-4 rad step: accept the LSB that encodes the limit.
        fins = [_snap(float(signals[n]), MAX_FIN_ANGLE_RAD, 0.5e-4) for n in ("Rudder", "Elevator")]
        rpm = _snap(float(signals["PropellerRpm"]), MAX_PROPELLER_RPM, 0.05)
        return ActuatorCommand(rpm, fins[0], fins[1], time_s)

    # ----- telemetry -----------------------------------------------------------------------
    def telemetry_frames(self, tel: Telemetry, counter: int) -> list[can.Message]:
        """The frames of one snapshot, in sending order.

        Raises:
            MessageError: ``time_s`` negative or non-finite.
        """
        if not 0.0 <= tel.time_s <= self.limits("MLY_TEL_TIME", "TimeS")[1]:  # NaN fails too
            raise MessageError(f"telemetry time_s must be in 0..2.8e8 s for CAN, got {tel.time_s!r}")
        # Every value below is clipped to its range first, so cantools' range check is skipped.
        frames = [self.encode("MLY_TEL_TIME", {"TimeS": tel.time_s}, counter, strict=False)]
        present = nonfinite = saturated = 0
        for name, mapping in TELEMETRY_FRAMES.items():
            if all(getattr(tel, f) is None for f in mapping.values()):
                continue
            signals = {}
            for sig_name, f in mapping.items():
                value = getattr(tel, f)
                raw, flags = _to_range(value, *self.limits(name, sig_name))
                signals[sig_name] = raw
                present |= _BIT[f] if value is not None else 0
                nonfinite |= _BIT[f] if flags & 1 else 0
                saturated |= _BIT[f] if flags & 2 else 0
            frames.append(self.encode(name, signals, counter, strict=False))
        frames.append(self.encode("MLY_TEL_END", {"Present": present, "NonFinite": nonfinite,
                                                  "Saturated": saturated}, counter, strict=False))
        return frames

    # ----- status --------------------------------------------------------------------------
    def status_frames(self, status: VehicleStatus, counter: int) -> list[can.Message]:
        """MLY_FAULT per active fault (at most 15), then MLY_VEHICLE_HB."""
        faults = status.faults[:15]
        kinds = self._choices("MLY_FAULT", "Kind")
        targets = self._choices("MLY_FAULT", "Target")
        frames: list[can.Message] = []
        for i, fault in enumerate(faults):
            kind, _, target = fault.partition(":")
            frames.append(self.encode("MLY_FAULT", {"Index": i, "Kind": kinds.get(kind, 0),
                                                    "Target": targets.get(target, 0)}, counter))
        frames.append(self.encode("MLY_VEHICLE_HB", {
            "Armed": int(status.armed), "Deadman": int(status.deadman), "FaultCount": len(faults),
            "RejectedCommands": min(status.rejected_commands, 65535),
            "VehicleTime": min(max(status.time_s, 0.0), 1073741.823)}, counter))
        return frames

    def limits(self, frame: str, signal: str) -> tuple[float, float]:
        """DBC range of one signal, physical units."""
        return self._limits[(frame, signal)]  # every MULLAYA signal has a range

    def fault_name(self, signals: dict[str, Any]) -> str:
        """``kind:target`` of a MLY_FAULT frame (``other`` for codes this side does not know)."""
        kinds = {v: k for k, v in self._choices("MLY_FAULT", "Kind").items()}
        targets = {v: k for k, v in self._choices("MLY_FAULT", "Target").items()}
        return f"{kinds.get(int(signals['Kind']), 'other')}:{targets.get(int(signals['Target']), 'other')}"

    def _choices(self, frame: str, signal: str) -> dict[str, int]:
        choices: dict[Any, Any] = dict(self._by_name[frame].get_signal_by_name(signal).choices or {})
        return {str(name): int(value) for value, name in choices.items()}


def _snap(value: float, limit: float, tolerance: float) -> float:
    if limit < abs(value) <= limit + tolerance:
        return math.copysign(limit, value)
    return value


def _to_range(value: float | None, lo: float, hi: float) -> tuple[float, int]:
    """Wire value and flags (1 non-finite, 2 saturated) for one optional reading."""
    if value is None:
        return 0.0, 0
    if math.isnan(value):
        return 0.0, 1
    if math.isinf(value):
        return (hi if value > 0 else lo), 3
    if value > hi:
        return hi, 2
    if value < lo:
        return lo, 2
    return value, 0


def _from_wire(raw: float, bit: int, present: int, nonfinite: int, saturated: int,
               lo: float, hi: float) -> float | None:
    if not present & bit:
        return None
    if nonfinite & bit:
        if saturated & bit:
            return math.inf if raw >= (lo + hi) / 2 else -math.inf
        return math.nan
    return float(raw)


def counter_delta(counter: int, last: int) -> int:
    """Steps from ``last`` to ``counter`` on the 4-bit ring (0..15)."""
    return (counter - last) % 16


@dataclass
class TelemetryAssembler:
    """Collects one snapshot's frames (same counter) and yields its Telemetry at MLY_TEL_END.

    ``feed`` raises FrameError when a frame belongs to no open snapshot or a snapshot is stale;
    the partial snapshot is then dropped whole.
    """

    codec: CanCodec
    _counter: int | None = None
    _time_s: float = 0.0
    _raw: dict[str, float] = field(default_factory=dict)
    _last_counter: int | None = None
    _last_time_s: float | None = None

    def feed(self, name: str, signals: dict[str, Any]) -> Telemetry | None:
        """Take one decoded vehicle frame; return a snapshot when it completed one."""
        counter = int(signals["Counter"])
        if name == "MLY_TEL_TIME":
            cut_short = self._counter is not None
            self._counter, self._time_s, self._raw = counter, float(signals["TimeS"]), {}
            if self._last_counter is not None and counter_delta(counter, self._last_counter) == 0:
                self._counter = None
                raise FrameError("stale telemetry: snapshot counter repeated")
            if cut_short:
                raise FrameError("telemetry snapshot cut short (no MLY_TEL_END)")
            return None
        if name not in TELEMETRY_FRAMES and name != "MLY_TEL_END":
            return None
        if self._counter is None or counter != self._counter:
            self._counter = None
            raise FrameError(f"{name}: counter {counter} outside the open snapshot")
        if name != "MLY_TEL_END":
            for sig_name, f in TELEMETRY_FRAMES[name].items():
                self._raw[f] = float(signals[sig_name])
            return None
        self._counter = None
        present, nonfinite, saturated = (int(signals[k]) for k in ("Present", "NonFinite", "Saturated"))
        missing = [f for f, bit in _BIT.items() if present & bit and f not in self._raw]
        if missing:
            raise FrameError(f"telemetry snapshot incomplete (missing {', '.join(missing)})")
        if self._last_time_s is not None and self._time_s < self._last_time_s:
            raise FrameError(f"stale telemetry: {self._time_s:.6f} s after {self._last_time_s:.6f} s")
        self._last_counter, self._last_time_s = counter, self._time_s
        values = {}
        for frame, mapping in TELEMETRY_FRAMES.items():
            for sig_name, f in mapping.items():
                values[f] = _from_wire(self._raw.get(f, 0.0), _BIT[f], present, nonfinite, saturated,
                                       *self.codec.limits(frame, sig_name))
        return Telemetry(self._time_s, **values)


@dataclass
class StatusAssembler:
    """Collects MLY_FAULT frames and yields a VehicleStatus at each MLY_VEHICLE_HB."""

    codec: CanCodec
    _faults: dict[int, str] = field(default_factory=dict)

    def feed(self, name: str, signals: dict[str, Any]) -> VehicleStatus | None:
        """Take one decoded vehicle frame; return the status at a heartbeat."""
        if name == "MLY_FAULT":
            self._faults[int(signals["Index"])] = self.codec.fault_name(signals)
        elif name == "MLY_VEHICLE_HB":
            count = int(signals["FaultCount"])
            faults = tuple(self._faults.get(i, "other:other") for i in range(count))
            self._faults = {}
            return VehicleStatus(
                time_s=float(signals["VehicleTime"]),
                arm_state=ArmState.ARMED if signals["Armed"] else ArmState.DISARMED,
                deadman=bool(signals["Deadman"]),
                rejected_commands=int(signals["RejectedCommands"]),
                faults=faults,
            )
        return None
