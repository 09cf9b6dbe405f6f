"""No observer: the navigation state is the latest raw reading of each sensor.

This is how the paper's PID baselines see the vehicle ("PID suffers from sensor noise because it
lacks an observer"); it exists to measure exactly that, next to :class:`NavigationFilter`.
"""

from __future__ import annotations

import numpy as np

from firmware_iface.messages import Telemetry
from hil.navigation.ekf import _GROUPS, NavigationError, Rejection
from hil.navstate import NavState


class RawNavigator:
    """Holds the newest reading of every state; a missing reading keeps the previous value."""

    def __init__(self) -> None:
        self._x: np.ndarray | None = None

    @property
    def initialised(self) -> bool:
        """True after the first snapshot."""
        return self._x is not None

    @property
    def covariance_diag(self) -> np.ndarray:
        """Unknown: NaN (no observer, no covariance)."""
        return np.full(12, np.nan)

    unhealthy_reason: str | None = None
    """Raw readings are never judged against a prediction: nothing to be unhealthy about."""

    def take_rejections(self) -> list[Rejection]:
        """No gate, so no refused readings."""
        return []

    @property
    def state(self) -> NavState:
        """The newest readings as a NavState.

        Raises:
            NavigationError: before the first snapshot.
        """
        if self._x is None:
            raise NavigationError("raw navigation has no reading yet")
        return NavState.from_array(self._x)

    def initialise(self, t_s: float, telemetry: Telemetry, position_guess: tuple[float, float] = (0.0, 0.0)) -> NavState:
        """Start from a snapshot (missing readings start at zero, the position at the guess)."""
        self._x = np.zeros(12)
        self._x[0:2] = position_guess
        return self.update(t_s, telemetry)

    def update(self, t_s: float, telemetry: Telemetry | None) -> NavState:
        """Take the snapshot's readings as the state.

        Raises:
            NavigationError: not initialised, or a non-finite reading.
        """
        if self._x is None:
            raise NavigationError("initialise raw navigation before updating it")
        if telemetry is not None:
            bad = telemetry.non_finite_fields()
            if bad:
                raise NavigationError(f"non-finite readings: {', '.join(bad)}")
            for names, idx in _GROUPS.values():
                values = [getattr(telemetry, n) for n in names]
                if all(v is not None for v in values):
                    self._x[list(idx)] = values
        return self.state
