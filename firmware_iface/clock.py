"""Clocks a link offers to whoever runs a control loop over it.

A real vehicle link runs on the event loop's monotonic clock. The in-process SIL plant can offer
a virtual clock instead: ``sleep_until`` then advances the plant to that time and returns at once,
so the same control loop runs as fast as the CPU allows.
"""

from __future__ import annotations

import asyncio
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """Time source of a link, s."""

    @property
    def virtual(self) -> bool:
        """True when time advances only as the loop asks (SIL), False for wall-clock time."""
        ...

    def now(self) -> float:
        """Current time, s (monotonic; the origin is arbitrary)."""
        ...

    async def sleep_until(self, t: float) -> None:
        """Return once ``now() >= t``; returns at once if that is already so."""
        ...


class MonotonicClock:
    """Wall-clock time from the running event loop (``loop.time()``)."""

    virtual = False

    def now(self) -> float:
        """Event loop time, s."""
        return asyncio.get_running_loop().time()

    spin_s = 0.0015
    """The last part of a wait is spent yielding (``sleep(0)``) instead of in the selector, whose
    millisecond timeout granularity would otherwise make every tick up to 1 ms late."""

    async def sleep_until(self, t: float) -> None:
        """Sleep until event loop time ``t``, s."""
        delay = t - self.now()
        if delay > self.spin_s:
            await asyncio.sleep(delay - self.spin_s)
        # A zero sleep still yields, so readers of the link get to run even in a late tick.
        await asyncio.sleep(0)
        while self.now() < t:
            await asyncio.sleep(0)
