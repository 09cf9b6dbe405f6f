"""The vehicle's firmware logic, shared by every SIL transport (in-process, MAVLink, CAN).

It owns what the real firmware owns: the arm state, which commands are applied, and the
vehicle-side deadman. Wire transports decode frames, then call :meth:`Firmware.handle_command` for
a valid command or :meth:`Firmware.reject_command` for one that failed validation or signing.
"""

from __future__ import annotations

import math

from firmware_iface.messages import ActuatorCommand, ArmState, Telemetry, VehicleStatus
from sim.errors import PlantInputError
from sim.plant import Plant

DEADMAN_S = 0.5
"""No valid actuator command for this long (while armed) means propeller off and fins neutral, s."""

DEADMAN_RANGE_S: tuple[float, float] = (0.1, 5.0)
"""Accepted deadman timeouts, s. Below the low end a bridge at its slowest control rates trips it
between two good commands; above the high end it no longer stops a vehicle whose operator is
gone before the vehicle has run far (ArduSub's pilot-input timeout is 3 s)."""


class DeadmanRangeError(PlantInputError):
    """A deadman timeout outside :data:`DEADMAN_RANGE_S` (or not a finite number)."""


def check_deadman(deadman_s: float) -> float:
    """``deadman_s`` as a float if it is within :data:`DEADMAN_RANGE_S`.

    Raises:
        DeadmanRangeError: out of range, non-finite or not a number.
    """
    low, high = DEADMAN_RANGE_S
    if isinstance(deadman_s, bool) or not isinstance(deadman_s, (int, float)) or not (
            math.isfinite(deadman_s) and low <= deadman_s <= high):
        raise DeadmanRangeError(f"deadman timeout must be {low:g}..{high:g} s, got {deadman_s!r}")
    return float(deadman_s)


class Firmware:
    """Arm state, command gating and the deadman around one :class:`~sim.plant.Plant`.

    Args:
        plant: the plant the firmware drives.
        deadman_s: deadman timeout, s (within :data:`DEADMAN_RANGE_S`). ArduSub's SITL has no
            pilot-input timeout; this one does.

    Raises:
        DeadmanRangeError: ``deadman_s`` is out of range.
    """

    def __init__(self, plant: Plant, *, deadman_s: float = DEADMAN_S) -> None:
        self.plant = plant
        self.deadman_s = check_deadman(deadman_s)
        self._armed = False
        self._deadman = False
        self._last_command_s = 0.0
        self.rejected_commands = 0
        self.last_rejection: str | None = None
        self.applied_commands = 0
        self.plant.apply(ActuatorCommand.neutral())

    @property
    def time_s(self) -> float:
        """Vehicle time, s."""
        return self.plant.time_s

    @property
    def armed(self) -> bool:
        """True while commands are applied."""
        return self._armed

    def handle_command(self, command: ActuatorCommand) -> bool:
        """Apply a decoded, valid command if armed; returns True if it was applied.

        A command that arrives while disarmed is counted as rejected: it never moves an actuator.
        """
        if not self._armed:
            self.reject_command("command while disarmed")
            return False
        self.plant.apply(command)
        self._last_command_s = self.time_s
        self._deadman = False
        self.applied_commands += 1
        return True

    def reject_command(self, reason: str) -> None:
        """Count a command that was dropped (corrupt, stale, unsigned, out of range, disarmed)."""
        self.rejected_commands += 1
        self.last_rejection = reason

    def set_armed(self, armed: bool) -> bool:
        """Arm or disarm; returns False when arming is refused (the plant reports a stuck actuator)."""
        if armed and any(name.startswith("stuck:") for name in self.plant.active_faults()):
            return False
        self._armed = armed
        self._last_command_s = self.time_s
        self._deadman = False
        if not armed:
            self.plant.apply(ActuatorCommand.neutral(self.time_s))
        return True

    def step(self, duration_s: float) -> None:
        """Advance the plant by ``duration_s`` s, tripping the deadman at its exact time."""
        end = self.time_s + duration_s
        if self._armed and not self._deadman:
            deadline = self._last_command_s + self.deadman_s
            if deadline < end:
                self.plant.advance(max(0.0, deadline - self.time_s))
                self._deadman = True
                self.plant.apply(ActuatorCommand.neutral(self.time_s))
        self.plant.advance(max(0.0, end - self.time_s))

    def telemetry(self) -> Telemetry | None:
        """The sensor snapshot now (None in a telemetry dropout or while delayed)."""
        return self.plant.measure()

    def status(self) -> VehicleStatus:
        """The firmware's status now."""
        return VehicleStatus(
            time_s=self.time_s,
            arm_state=ArmState.ARMED if self._armed else ArmState.DISARMED,
            deadman=self._deadman,
            rejected_commands=self.rejected_commands,
            faults=self.plant.active_faults(),
        )
