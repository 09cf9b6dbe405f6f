"""What every guidance-driven baseline holds: a guidance law, a step clock and its latest internals.

:class:`GuidedController` keeps the guidance, a :class:`~hil.control.base.StepClock` and the
internals of the last call, and resets them together with the subclass's own loops
(``_reset_loops``). :class:`AutopilotController` adds a fin-angle
:class:`~hil.control.autopilot.Autopilot` as those loops. Subclasses write ``__call__`` and ``done``.
"""

from __future__ import annotations

from typing import Generic, Protocol, TypeVar

from hil.control.autopilot import Autopilot
from hil.control.base import StepClock


class _Guidance(Protocol):
    def reset(self) -> None: ...


G = TypeVar("G", bound=_Guidance)


class GuidedController(Generic[G]):
    """Guidance, step clock and latest internals of a baseline controller.

    Args:
        guidance: the guidance law (anything with ``reset``).
        nominal_dt_s: step on the first call, s.
    """

    def __init__(self, guidance: G, nominal_dt_s: float) -> None:
        self.guidance = guidance
        self.clock = StepClock(nominal_dt_s)
        self._internals: dict[str, float] = {}

    def reset(self) -> None:
        """Back to the start of an episode: zeroed loops, guidance and clock reset, no internals."""
        self._reset_loops()
        self.guidance.reset()
        self.clock.reset()
        self._internals = {}

    def _reset_loops(self) -> None:
        """Zero the subclass's loops (none here)."""

    def internals(self) -> dict[str, float]:
        """Latest references, errors, efforts and loop terms."""
        return dict(self._internals)


class AutopilotController(GuidedController[G]):
    """A guidance law whose references drive a fin-angle :class:`Autopilot`.

    Args:
        guidance: the guidance law.
        autopilot: the speed/heading/pitch loops.
        nominal_dt_s: step on the first call, s.
    """

    def __init__(self, guidance: G, autopilot: Autopilot, nominal_dt_s: float) -> None:
        super().__init__(guidance, nominal_dt_s)
        self.autopilot = autopilot

    def _reset_loops(self) -> None:
        self.autopilot.reset()
