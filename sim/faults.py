"""Faults to inject into the plant: sensor dropout, freeze and NaN, delayed telemetry, stuck actuators.

A fault is active over ``start_s <= t < end_s`` of plant time. From the command line a fault is
written ``KIND:TARGET[=VALUE][@START[-END]]``, for example:

* ``nan:depth@10-20``       depth reads NaN from 10 s to 20 s
* ``dropout:telemetry@30``  no telemetry at all from 30 s on
* ``dropout:position``      no position fixes
* ``freeze:attitude@5-15``  attitude holds its last reading
* ``delay:telemetry=0.8@0`` telemetry arrives 0.8 s late
* ``stuck:rudder@12``       the rudder stays where it was at 12 s (``stuck:rudder=0.1`` forces 0.1 rad)
* ``offset:depth=500@3``    depth reads 500 m too deep from 3 s (a bias, or an implausible reading)
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from firmware_iface.limits import MAX_FIN_ANGLE_RAD, MAX_PROPELLER_RPM
from sim.errors import FaultSpecError

SENSORS: tuple[str, ...] = ("depth", "attitude", "rates", "dvl", "position", "actuators")
ACTUATORS: tuple[str, ...] = ("propeller", "rudder", "elevator")
_TARGETS: dict[str, tuple[str, ...]] = {
    "dropout": SENSORS + ("telemetry",),
    "freeze": SENSORS,
    "nan": SENSORS,
    "delay": ("telemetry",),
    "stuck": ACTUATORS,
    "offset": SENSORS,
}
_SPEC = re.compile(
    r"^(?P<kind>[a-z]+):(?P<target>[a-z]+)(?:=(?P<value>[-+0-9.eE]+))?"
    r"(?:@(?P<start>[0-9.eE+]+)(?:-(?P<end>[0-9.eE+]*))?)?$"
)


@dataclass(frozen=True)
class Fault:
    """One fault.

    Attributes:
        kind: ``dropout``, ``freeze``, ``nan``, ``delay``, ``stuck`` or ``offset``.
        target: a sensor (depth, attitude, rates, dvl, position, actuators), ``telemetry``, or an
            actuator (propeller, rudder, elevator).
        start_s, end_s: active over start_s <= t < end_s of plant time, s.
        value: the delay in s for ``delay``; the forced position for ``stuck`` (rpm or rad; None
            holds the position at the fault's start); the bias added to each reading for ``offset``.
    """

    kind: str
    target: str
    start_s: float = 0.0
    end_s: float = math.inf
    value: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in _TARGETS:
            raise FaultSpecError(f"unknown fault kind {self.kind!r}; known: {', '.join(_TARGETS)}")
        if self.target not in _TARGETS[self.kind]:
            raise FaultSpecError(
                f"fault {self.kind!r} cannot target {self.target!r}; choose from {', '.join(_TARGETS[self.kind])}"
            )
        if not (math.isfinite(self.start_s) and self.start_s >= 0 and self.end_s > self.start_s):
            raise FaultSpecError(f"fault window must satisfy 0 <= start < end, got {self.start_s}..{self.end_s}")
        if self.kind == "delay" and (self.value is None or not math.isfinite(self.value) or self.value <= 0):
            raise FaultSpecError("a delay fault needs a positive delay in seconds, e.g. delay:telemetry=0.5")
        if self.kind == "offset" and self.value is None:
            raise FaultSpecError("an offset fault needs a value, e.g. offset:depth=500")
        if self.value is not None and not math.isfinite(self.value):
            raise FaultSpecError(f"fault value must be finite, got {self.value}")
        if self.kind == "stuck" and self.value is not None:
            _check_stuck_value(self.target, self.value)

    def active(self, t: float) -> bool:
        """True while the fault applies at plant time ``t``, s."""
        return self.start_s <= t < self.end_s

    @classmethod
    def parse(cls, spec: str) -> "Fault":
        """Parse ``KIND:TARGET[=VALUE][@START[-END]]`` (see the module docstring).

        Raises:
            FaultSpecError: the text does not have that form or names an unknown kind or target.
        """
        match = _SPEC.match(spec.strip())
        if not match:
            raise FaultSpecError(f"cannot parse fault {spec!r}; expected KIND:TARGET[=VALUE][@START[-END]]")
        try:
            value = float(match["value"]) if match["value"] else None
            start = float(match["start"]) if match["start"] else 0.0
            end = float(match["end"]) if match["end"] else math.inf
        except ValueError as exc:
            raise FaultSpecError(f"cannot parse numbers in fault {spec!r}") from exc
        return cls(match["kind"], match["target"], start, end, value)


def _check_stuck_value(target: str, value: float) -> None:
    """A stuck actuator can only hold a position the firmware could have commanded (the wire's
    range); the plant checks its own, tighter mechanical limits when it is given the schedule."""
    if target == "propeller":
        if not 0.0 <= value <= MAX_PROPELLER_RPM:
            raise FaultSpecError(
                f"stuck:propeller={value:g} is out of range: the propeller runs 0..{MAX_PROPELLER_RPM:g} rpm")
    elif abs(value) > MAX_FIN_ANGLE_RAD:
        raise FaultSpecError(
            f"stuck:{target}={value:g} is out of range: a fin angle is in rad, "
            f"within +/-{MAX_FIN_ANGLE_RAD:.4f} rad ({math.degrees(MAX_FIN_ANGLE_RAD):g} deg) on the wire")


class FaultSchedule:
    """The faults of one run, queried by the sensors, actuators and telemetry output."""

    def __init__(self, faults: list[Fault] | tuple[Fault, ...] = ()) -> None:
        self.faults: tuple[Fault, ...] = tuple(faults)

    @classmethod
    def parse(cls, specs: list[str] | tuple[str, ...]) -> "FaultSchedule":
        """Build from command-line fault specs. Raises FaultSpecError."""
        return cls([Fault.parse(s) for s in specs])

    def find(self, kind: str, target: str, t: float) -> Fault | None:
        """The first active fault of this kind on this target at time ``t``, or None."""
        for fault in self.faults:
            if fault.kind == kind and fault.target == target and fault.active(t):
                return fault
        return None

    def active_names(self, t: float) -> tuple[str, ...]:
        """``"kind:target"`` of every fault active at ``t`` (for the vehicle status)."""
        return tuple(f"{f.kind}:{f.target}" for f in self.faults if f.active(t))
