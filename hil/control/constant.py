"""A controller that always asks for the same command (for tests and envelope trials)."""

from __future__ import annotations

from firmware_iface.messages import ActuatorCommand
from hil.navstate import NavState


class ConstantController:
    """Returns ``command`` (with the tick's time stamp) every tick; never done.

    Args:
        command: the command to repeat.
    """

    def __init__(self, command: ActuatorCommand) -> None:
        self.command = command
        self.calls = 0

    def reset(self) -> None:
        """Nothing to forget but the call count."""
        self.calls = 0

    def __call__(self, t: float, state: NavState) -> ActuatorCommand:
        """The fixed command, stamped ``t`` (s)."""
        self.calls += 1
        return ActuatorCommand(self.command.propeller_rpm, self.command.rudder_rad, self.command.elevator_rad, t)

    def internals(self) -> dict[str, float]:
        """The commanded values."""
        return {"rpm": self.command.propeller_rpm, "rudder_rad": self.command.rudder_rad,
                "elevator_rad": self.command.elevator_rad}

    @property
    def done(self) -> bool:
        """Never: the episode ends on duration or an envelope limit."""
        return False
