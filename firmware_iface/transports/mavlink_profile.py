"""The MULLAYA MAVLink profile: which standard messages carry what, with what scaling.

Pure functions from :mod:`firmware_iface.messages` to pymavlink message objects and back; no
sockets here. ``docs/mavlink.md`` is the prose version of this module and states the rates.

One telemetry snapshot is a burst of messages sent back to back and stamped with the same time:
ACTUATOR_OUTPUT_STATUS first (always: it opens the burst and carries the microsecond stamp),
ATTITUDE, SCALED_PRESSURE, LOCAL_POSITION_NED, ODOMETRY (each only when one of its fields is
present) and NAMED_VALUE_INT
``MLY_TEL`` last, whose value is the presence mask of the optional Telemetry fields. The mask is
what lets ``None`` (no reading) and NaN (a reading that is NaN) both round-trip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TypeAlias

from pymavlink.dialects.v20 import common as mavlink2

from firmware_iface.errors import FrameError, MessageError
from firmware_iface.limits import MAX_FIN_ANGLE_RAD, MAX_PROPELLER_RPM
from firmware_iface.messages import TELEMETRY_FIELDS, ActuatorCommand, ArmState, Telemetry, VehicleStatus

Message: TypeAlias = mavlink2.MAVLink_message

VEHICLE_SYSTEM_ID = 1
VEHICLE_COMPONENT_ID = mavlink2.MAV_COMP_ID_AUTOPILOT1
BRIDGE_SYSTEM_ID = 200
"""The bridge's own system id: never 255, which ground stations use."""
BRIDGE_COMPONENT_ID = mavlink2.MAV_COMP_ID_ONBOARD_COMPUTER

TELEMETRY_MARKER = "MLY_TEL"
"""NAMED_VALUE_INT name that ends a snapshot; its value is the presence mask."""
FAULT_PREFIX = "FAULT "
"""STATUSTEXT prefix of one active fault: ``FAULT i/n kind:target``."""

SURFACE_PRESSURE_HPA = 1013.25
WATER_DENSITY_KG_M3 = 1025.0
GRAVITY_M_S2 = 9.80665
HPA_PER_M = WATER_DENSITY_KG_M3 * GRAVITY_M_S2 / 100.0
"""Gauge pressure per metre of sea water, hPa/m (about 100.5)."""

_U16_MAX = 0xFFFF

OPTIONAL_FIELDS: tuple[str, ...] = TELEMETRY_FIELDS[1:]
"""Telemetry fields that may be None, in presence-mask bit order (bit 0 = depth_m)."""
_BIT = {name: 1 << i for i, name in enumerate(OPTIONAL_FIELDS)}
_ATTITUDE = ("roll_rad", "pitch_rad", "yaw_rad", "p_rad_s", "q_rad_s", "r_rad_s")
_POSITION = ("north_m", "east_m", "depth_m")
_DVL = ("u_m_s", "v_m_s", "w_m_s")
_ACTUATORS = ("propeller_rpm", "rudder_rad", "elevator_rad")


def _value(tel: Telemetry, name: str) -> float:
    value = getattr(tel, name)
    return math.nan if value is None else float(value)


def _stamp_us(time_s: float) -> int:
    if not (math.isfinite(time_s) and time_s >= 0.0):
        raise MessageError(f"telemetry time_s must be finite and >= 0 for MAVLink, got {time_s!r}")
    return int(round(time_s * 1e6))


def _euler_to_quaternion(roll: float, pitch: float, yaw: float) -> list[float]:
    if not all(math.isfinite(a) for a in (roll, pitch, yaw)):
        return [math.nan, 0.0, 0.0, 0.0]  # MAVLink: NaN first element = orientation unknown
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def _body_to_ned(roll: float, pitch: float, yaw: float, uvw: tuple[float, float, float]) -> tuple[float, float, float]:
    """Rotate a body velocity to NED with Fossen's R_zyx(phi, theta, psi), m/s."""
    if not all(math.isfinite(a) for a in (roll, pitch, yaw)):
        return (math.nan, math.nan, math.nan)
    u, v, w = uvw
    cph, sph, cth, sth = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cps, sps = math.cos(yaw), math.sin(yaw)
    return (
        cps * cth * u + (-sps * cph + cps * sth * sph) * v + (sps * sph + cps * cph * sth) * w,
        sps * cth * u + (cps * cph + sph * sth * sps) * v + (-cps * sph + sth * sps * cph) * w,
        -sth * u + cth * sph * v + cth * cph * w,
    )


# ----- telemetry ----------------------------------------------------------------------------
def presence_mask(tel: Telemetry) -> int:
    """Bit ``i`` set when ``OPTIONAL_FIELDS[i]`` is not None."""
    return sum(bit for name, bit in _BIT.items() if getattr(tel, name) is not None)


def encode_telemetry(tel: Telemetry) -> list[Message]:
    """The burst of messages for one snapshot, in sending order.

    Raises:
        MessageError: ``time_s`` is negative or non-finite (MAVLink stamps are unsigned).
    """
    t_us = _stamp_us(tel.time_s)
    t_ms = (t_us // 1000) & 0xFFFFFFFF
    mask = presence_mask(tel)
    present = {name for name, bit in _BIT.items() if mask & bit}
    v = {name: _value(tel, name) for name in OPTIONAL_FIELDS}
    active = sum(1 << i for i, n in enumerate(_ACTUATORS) if n in present)
    out: list[Message] = [
        mavlink2.MAVLink_actuator_output_status_message(t_us, active, [v[n] for n in _ACTUATORS] + [0.0] * 29)
    ]
    if present.intersection(_ATTITUDE):
        out.append(mavlink2.MAVLink_attitude_message(t_ms, *(v[n] for n in _ATTITUDE)))
    if "depth_m" in present:
        gauge = v["depth_m"] * HPA_PER_M
        out.append(mavlink2.MAVLink_scaled_pressure_message(t_ms, SURFACE_PRESSURE_HPA + gauge, gauge, 1500, 0))
    if present.intersection(_POSITION):
        ned = _body_to_ned(v["roll_rad"], v["pitch_rad"], v["yaw_rad"], (v["u_m_s"], v["v_m_s"], v["w_m_s"]))
        out.append(mavlink2.MAVLink_local_position_ned_message(t_ms, v["north_m"], v["east_m"], v["depth_m"], *ned))
    if present.intersection(_DVL):
        unknown_cov = [math.nan] + [0.0] * 20  # MAVLink: NaN first element = covariance unknown
        out.append(
            mavlink2.MAVLink_odometry_message(
                t_us, mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_BODY_FRD,
                v["north_m"], v["east_m"], v["depth_m"],
                _euler_to_quaternion(v["roll_rad"], v["pitch_rad"], v["yaw_rad"]),
                v["u_m_s"], v["v_m_s"], v["w_m_s"], v["p_rad_s"], v["q_rad_s"], v["r_rad_s"],
                unknown_cov, unknown_cov, 0, mavlink2.MAV_ESTIMATOR_TYPE_NAIVE, 100,
            )
        )
    out.append(mavlink2.MAVLink_named_value_int_message(t_ms, TELEMETRY_MARKER.encode(), mask))
    return out


@dataclass
class TelemetryAssembler:
    """Collects one snapshot's burst and yields the Telemetry at its NAMED_VALUE_INT marker.

    Raises FrameError from ``feed`` when a burst is inconsistent (mixed stamps, missing parts,
    time going backwards); the partial snapshot is then dropped whole.
    """

    _t_us: int | None = None
    _values: dict[str, float] = field(default_factory=dict)
    _last_time_s: float | None = None

    def feed(self, msg: Message) -> Telemetry | None:
        """Take one message; return a snapshot when ``msg`` completed one."""
        kind = msg.get_type()
        if kind == "ACTUATOR_OUTPUT_STATUS":
            try:
                self._start(msg.time_usec)
            finally:
                self._values.update(zip(_ACTUATORS, msg.actuator[:3], strict=True))
        elif kind == "ATTITUDE":
            self._check_ms(msg.time_boot_ms)
            self._values.update(zip(_ATTITUDE, (msg.roll, msg.pitch, msg.yaw,
                                                msg.rollspeed, msg.pitchspeed, msg.yawspeed), strict=True))
        elif kind == "SCALED_PRESSURE":
            self._check_ms(msg.time_boot_ms)
            self._values["depth_m"] = msg.press_diff / HPA_PER_M
        elif kind == "LOCAL_POSITION_NED":
            self._check_ms(msg.time_boot_ms)
            self._values["north_m"], self._values["east_m"] = msg.x, msg.y
        elif kind == "ODOMETRY":
            self._check_us(msg.time_usec)
            self._values.update(zip(_DVL, (msg.vx, msg.vy, msg.vz), strict=True))
        elif kind == "NAMED_VALUE_INT" and _name(msg) == TELEMETRY_MARKER:
            return self._finish(msg.time_boot_ms, msg.value)
        return None

    def _start(self, t_us: int) -> None:
        # ACTUATOR_OUTPUT_STATUS opens a burst and carries the exact stamp.
        unfinished = self._t_us is not None or bool(self._values)
        self._reset()
        self._t_us = t_us
        if unfinished:
            raise FrameError("telemetry burst cut short (its NAMED_VALUE_INT marker never came)")

    def _check_ms(self, t_ms: int) -> None:
        if self._t_us is None or (self._t_us // 1000) & 0xFFFFFFFF != t_ms:
            self._reset()
            raise FrameError("telemetry message outside its burst (stamp mismatch or burst start lost)")

    def _check_us(self, t_us: int) -> None:
        if self._t_us != t_us:
            self._reset()
            raise FrameError("telemetry message outside its burst (stamp mismatch or burst start lost)")

    def _finish(self, t_ms: int, mask: int) -> Telemetry | None:
        t_us, values = self._t_us, self._values
        self._reset()
        if t_us is None or (t_us // 1000) & 0xFFFFFFFF != t_ms:
            raise FrameError("telemetry marker without its ACTUATOR_OUTPUT_STATUS")
        missing = [n for n, bit in _BIT.items() if mask & bit and n not in values]
        if missing or mask >> len(OPTIONAL_FIELDS):
            raise FrameError(f"telemetry burst incomplete (missing {', '.join(missing) or 'mask bits'})")
        time_s = t_us / 1e6
        if self._last_time_s is not None and time_s < self._last_time_s:
            raise FrameError(f"stale telemetry: {time_s:.6f} s after {self._last_time_s:.6f} s")
        self._last_time_s = time_s
        return Telemetry(time_s, **{n: (float(values[n]) if mask & bit else None) for n, bit in _BIT.items()})

    def _reset(self) -> None:
        self._t_us = None
        self._values = {}


def _name(msg: Message) -> str:
    name = msg.name if isinstance(msg.name, str) else msg.name.decode("ascii", "replace")
    return name.rstrip("\x00")


# ----- actuator commands --------------------------------------------------------------------
def encode_command(cmd: ActuatorCommand, target_system: int = VEHICLE_SYSTEM_ID,
                   target_component: int = VEHICLE_COMPONENT_ID) -> Message:
    """SET_ACTUATOR_CONTROL_TARGET, group 0: controls[1] elevator, [2] rudder, [3] propeller.

    Scaling: fins as ``angle / 30 deg`` in -1..1, propeller as ``rpm / 3000`` in 0..1; signs are
    those of :mod:`firmware_iface.messages` (positive elevator pitches the nose down).
    """
    controls = [0.0, cmd.elevator_rad / MAX_FIN_ANGLE_RAD, cmd.rudder_rad / MAX_FIN_ANGLE_RAD,
                cmd.propeller_rpm / MAX_PROPELLER_RPM, 0.0, 0.0, 0.0, 0.0]
    t_us = int(round(max(cmd.time_s, 0.0) * 1e6))
    return mavlink2.MAVLink_set_actuator_control_target_message(t_us, 0, target_system, target_component, controls)


def decode_command(msg: Message) -> ActuatorCommand:
    """The command in a SET_ACTUATOR_CONTROL_TARGET.

    Raises:
        MessageError: wrong control group, a non-finite or out-of-range control.
    """
    if msg.group_mlx != 0:
        raise MessageError(f"actuator control group {msg.group_mlx} is not 0")
    controls = list(msg.controls)
    if not all(math.isfinite(c) for c in controls):
        raise MessageError("non-finite actuator control")
    elevator, rudder, throttle = controls[1], controls[2], controls[3]
    if not (-1.0 <= elevator <= 1.0 and -1.0 <= rudder <= 1.0 and 0.0 <= throttle <= 1.0):
        raise MessageError(f"actuator control outside its range: {controls[1:4]}")
    return ActuatorCommand(throttle * MAX_PROPELLER_RPM, rudder * MAX_FIN_ANGLE_RAD, elevator * MAX_FIN_ANGLE_RAD,
                           msg.time_usec / 1e6)


def encode_arm(armed: bool, confirmation: int = 0, target_system: int = VEHICLE_SYSTEM_ID,
               target_component: int = VEHICLE_COMPONENT_ID) -> Message:
    """COMMAND_LONG MAV_CMD_COMPONENT_ARM_DISARM, param1 = 1 to arm, 0 to disarm."""
    return mavlink2.MAVLink_command_long_message(
        target_system, target_component, mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, confirmation & 0xFF,
        1.0 if armed else 0.0, 0, 0, 0, 0, 0, 0,
    )


# ----- heartbeat and status -----------------------------------------------------------------
def bridge_heartbeat() -> Message:
    """The bridge's heartbeat: an onboard controller, not an autopilot and not a GCS."""
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE, 3
    )


def encode_status(status: VehicleStatus) -> list[Message]:
    """STATUSTEXT per active fault, SYSTEM_TIME, SYS_STATUS, then HEARTBEAT (which ends the burst)."""
    out: list[Message] = []
    n = len(status.faults)
    for i, name in enumerate(status.faults, 1):
        out.append(mavlink2.MAVLink_statustext_message(
            mavlink2.MAV_SEVERITY_WARNING, f"{FAULT_PREFIX}{i}/{n} {name}"[:50].encode(), 0, 0))
    t_ms = int(max(status.time_s, 0.0) * 1000) & 0xFFFFFFFF
    out.append(mavlink2.MAVLink_system_time_message(0, t_ms))
    sensors = (mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
               | mavlink2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
    # The geofence health bit set means "not breached" (as ArduPilot reports it), so a stock GCS
    # does not announce a breach of a fence the vehicle does not have.
    healthy = sensors | mavlink2.MAV_SYS_STATUS_GEOFENCE
    out.append(mavlink2.MAVLink_sys_status_message(
        sensors, sensors, healthy, 0, _U16_MAX, -1, -1, 0, min(status.rejected_commands, _U16_MAX),
        0, 0, 0, 0, 0, 0, 0))
    base_mode = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    if status.armed:
        base_mode |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
    # The deadman is a failsafe: MAV_STATE_CRITICAL says so in words every GCS shows. custom_mode
    # stays 0, which ground stations map to a mode name (ArduSub's table: STABILIZE).
    if status.deadman:
        state = mavlink2.MAV_STATE_CRITICAL
    else:
        state = mavlink2.MAV_STATE_ACTIVE if status.armed else mavlink2.MAV_STATE_STANDBY
    out.append(mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_SUBMARINE, mavlink2.MAV_AUTOPILOT_GENERIC, base_mode, 0, state, 3))
    return out


@dataclass
class StatusAssembler:
    """Turns the vehicle's status burst into a VehicleStatus at each HEARTBEAT."""

    _time_s: float = 0.0
    _rejected: int = 0
    _faults: dict[int, str] = field(default_factory=dict)

    def feed(self, msg: Message) -> VehicleStatus | None:
        """Take one message; return a status when ``msg`` is the vehicle's HEARTBEAT."""
        kind = msg.get_type()
        if kind == "SYSTEM_TIME":
            self._time_s = msg.time_boot_ms / 1000.0
        elif kind == "SYS_STATUS":
            self._rejected = msg.errors_comm
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode("ascii", "replace")
            if text.startswith(FAULT_PREFIX):
                index, _, name = text[len(FAULT_PREFIX):].partition(" ")
                try:
                    self._faults[int(index.split("/")[0])] = name.strip()
                except ValueError:
                    pass  # a STATUSTEXT from elsewhere that merely starts like ours
        elif kind == "HEARTBEAT" and msg.type == mavlink2.MAV_TYPE_SUBMARINE:
            # The burst carries every active fault before its HEARTBEAT: none seen means none.
            faults = tuple(self._faults[i] for i in sorted(self._faults))
            self._faults = {}
            armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            return VehicleStatus(
                time_s=self._time_s,
                arm_state=ArmState.ARMED if armed else ArmState.DISARMED,
                deadman=msg.system_status == mavlink2.MAV_STATE_CRITICAL,
                rejected_commands=self._rejected,
                faults=faults,
            )
        return None
