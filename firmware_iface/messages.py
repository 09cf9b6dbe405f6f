"""Typed messages exchanged with the MULLAYA firmware, as frozen dataclasses with SI units.

Frames: NED earth frame (x north, y east, z down) and the body frame of Fossen (x forward,
y starboard, z down), origin at the centre of buoyancy. Angles in radians, rates in rad/s.

Actuator sign conventions (those of Prestero's coefficient table):

* ``rudder_rad > 0`` pushes the tail to starboard, so the nose turns to **port**: the yaw
  rate r becomes negative and the heading psi decreases.
* ``elevator_rad > 0`` pushes the tail up, so the nose pitches **down**: theta decreases and
  depth z increases (the vehicle dives).
* ``propeller_rpm`` is 0..3000 and forward only; reverse is not supported by the ESC.

The wire codecs (MAVLink, CAN) are the only place that knows bytes; these classes only
validate values.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, fields

from firmware_iface.errors import MessageError
from firmware_iface.limits import MAX_FIN_ANGLE_RAD, MAX_PROPELLER_RPM


def _finite(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as exc:
        raise MessageError(f"{name} must be a number, got {value!r}") from exc
    if not math.isfinite(value):
        raise MessageError(f"{name} must be finite, got {value!r}")
    return value


@dataclass(frozen=True, slots=True)
class ActuatorCommand:
    """A set-point for the propeller and the two fin pairs.

    Attributes:
        propeller_rpm: propeller speed, rev/min, 0..3000.
        rudder_rad: rudder angle, rad, |.| <= 30 deg (positive turns the nose to port).
        elevator_rad: elevator angle, rad, |.| <= 30 deg (positive pitches the nose down).
        time_s: sender's timestamp, s (0 when unknown).

    Raises:
        MessageError: a value is non-finite or outside the protocol range.
    """

    propeller_rpm: float
    rudder_rad: float
    elevator_rad: float
    time_s: float = 0.0

    def __post_init__(self) -> None:
        rpm = _finite("propeller_rpm", self.propeller_rpm)
        rudder = _finite("rudder_rad", self.rudder_rad)
        elevator = _finite("elevator_rad", self.elevator_rad)
        _finite("time_s", self.time_s)
        if not 0.0 <= rpm <= MAX_PROPELLER_RPM:
            raise MessageError(f"propeller_rpm {rpm} outside 0..{MAX_PROPELLER_RPM:g} (no reverse)")
        for name, angle in (("rudder_rad", rudder), ("elevator_rad", elevator)):
            if abs(angle) > MAX_FIN_ANGLE_RAD + 1e-12:
                raise MessageError(
                    f"{name} {angle:.4f} outside +/-{MAX_FIN_ANGLE_RAD:.4f} rad "
                    f"({math.degrees(MAX_FIN_ANGLE_RAD):g} deg)"
                )
        # Normalise ints and numpy scalars to float so equality and encoding are predictable.
        object.__setattr__(self, "propeller_rpm", rpm)
        object.__setattr__(self, "rudder_rad", rudder)
        object.__setattr__(self, "elevator_rad", elevator)
        object.__setattr__(self, "time_s", float(self.time_s))

    @classmethod
    def neutral(cls, time_s: float = 0.0) -> "ActuatorCommand":
        """Propeller off, fins centred: what the deadman applies."""
        return cls(0.0, 0.0, 0.0, time_s)


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One snapshot of the vehicle's sensors and actuator feedback.

    A field is ``None`` when its sensor produced no reading for this snapshot (a position fix
    that is not due, a sensor in dropout). A present reading is passed on as the firmware
    reported it, NaN included: deciding that a NaN is fatal is the operator side's job.

    Attributes:
        time_s: vehicle time of the snapshot, s.
        depth_m: depth from the pressure sensor, m, positive down.
        roll_rad, pitch_rad, yaw_rad: attitude phi, theta, psi (AHRS), rad; yaw in (-pi, pi].
        p_rad_s, q_rad_s, r_rad_s: body angular rates, rad/s.
        u_m_s, v_m_s, w_m_s: body velocity over ground (DVL), m/s.
        north_m, east_m: horizontal position fix (x, y in NED), m.
        propeller_rpm, rudder_rad, elevator_rad: actual actuator positions (feedback).
    """

    time_s: float
    depth_m: float | None = None
    roll_rad: float | None = None
    pitch_rad: float | None = None
    yaw_rad: float | None = None
    p_rad_s: float | None = None
    q_rad_s: float | None = None
    r_rad_s: float | None = None
    u_m_s: float | None = None
    v_m_s: float | None = None
    w_m_s: float | None = None
    north_m: float | None = None
    east_m: float | None = None
    propeller_rpm: float | None = None
    rudder_rad: float | None = None
    elevator_rad: float | None = None

    def as_dict(self) -> dict[str, float | None]:
        """Field name -> value, for logs and CSV."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def non_finite_fields(self) -> list[str]:
        """Names of the present readings that are NaN or infinite."""
        return [
            name
            for name, value in self.as_dict().items()
            if value is not None and not math.isfinite(value)
        ]


TELEMETRY_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(Telemetry))


class ArmState(enum.Enum):
    """Whether the vehicle applies actuator commands."""

    DISARMED = "disarmed"
    ARMED = "armed"


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """The vehicle's own view of its state.

    Attributes:
        time_s: vehicle time, s.
        arm_state: armed or disarmed.
        deadman: True while the vehicle-side deadman holds the actuators neutral because no valid
            command arrived within its timeout (0.5 s).
        rejected_commands: count of commands dropped as invalid, unsigned or stale since boot.
        faults: names of active vehicle faults (free text, e.g. ``"stuck:rudder"``).
    """

    time_s: float
    arm_state: ArmState = ArmState.DISARMED
    deadman: bool = False
    rejected_commands: int = 0
    faults: tuple[str, ...] = field(default_factory=tuple)

    @property
    def armed(self) -> bool:
        """True when the vehicle applies commands."""
        return self.arm_state is ArmState.ARMED
