"""The controller interface the episode manager drives, and the navigation state it reads."""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

from firmware_iface.messages import ActuatorCommand
from hil.control.errors import ControlTimeError
from hil.navstate import NavState

__all__ = ["Controller", "NavState", "StepClock"]


@runtime_checkable
class Controller(Protocol):
    """A guidance law plus the loops that turn its errors into actuator commands.

    ``__call__`` is called once per control period with the vehicle time t (s, strictly
    increasing) and the filtered state; ``done`` turns True when the task is complete (last
    waypoint reached); ``internals`` returns the latest references, errors and loop terms for logs.
    """

    def reset(self) -> None:
        """Forget all loop and guidance state (start of an episode)."""
        ...

    def __call__(self, t: float, state: NavState) -> ActuatorCommand:
        """Command for time t (s) and state."""
        ...

    def internals(self) -> dict[str, float]:
        """Latest references, errors and PID terms by name (floats only)."""
        ...

    @property
    def done(self) -> bool:
        """True once the task is complete."""
        ...


class StepClock:
    """Turns the times of successive calls into step lengths dt (s).

    The first call returns ``nominal_dt_s``; later calls return the time since the previous one.

    Raises:
        ControlTimeError: a non-finite time or a time not after the previous one.
    """

    def __init__(self, nominal_dt_s: float) -> None:
        if not (math.isfinite(nominal_dt_s) and nominal_dt_s > 0.0):
            raise ControlTimeError(f"nominal dt must be > 0, got {nominal_dt_s!r}")
        self.nominal_dt_s = nominal_dt_s
        self.reset()

    def reset(self) -> None:
        """Forget the previous time."""
        self._t_prev: float | None = None

    def step(self, t: float) -> float:
        """dt for a call at time t (s)."""
        if not math.isfinite(t):
            raise ControlTimeError(f"controller time must be finite, got {t!r}")
        if self._t_prev is None:
            dt = self.nominal_dt_s
        elif t <= self._t_prev:
            raise ControlTimeError(f"controller time must increase: {t} after {self._t_prev}")
        else:
            dt = t - self._t_prev
        self._t_prev = t
        return dt
