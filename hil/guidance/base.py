"""What every guidance law offers a controller: one reference per tick, from the time and the state."""

from __future__ import annotations

from typing import Protocol

from hil.navstate import NavState


class Reference(Protocol):
    """One tick's reference: the desired values and the errors a learned policy may see."""

    def errors(self) -> dict[str, float]:
        """The tracking errors by name (``e_psi``, ``e_theta``...)."""
        ...


class Guidance(Protocol):
    """A guidance law (waypoint sequence, LOS path tracking...)."""

    @property
    def done(self) -> bool:
        """True once the task is finished (a path is never finished)."""
        ...

    def reset(self) -> None:
        """Back to the start of the task."""
        ...

    def update(self, t: float, state: NavState) -> Reference:
        """The reference at time ``t`` (s, from the start of the episode) for the filtered ``state``."""
        ...
