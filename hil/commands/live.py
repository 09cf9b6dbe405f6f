"""A one-line live status for dives: time, depth, speed, attitude and envelope margins."""

from __future__ import annotations

import math
import time

from rich.console import Console
from rich.live import Live
from rich.text import Text

from hil.episode.manager import TickInfo


class LiveStatus:
    """Refreshes at most ``max_hz`` times a wall-clock second; silent when not on a terminal."""

    def __init__(self, console: Console | None = None, max_hz: float = 5.0) -> None:
        self.console = console or Console(stderr=True)
        self._live: Live | None = None
        self._min_gap = 1.0 / max_hz
        self._last = 0.0
        self.last_line = ""

    def __enter__(self) -> "LiveStatus":
        if self.console.is_terminal:
            self._live = Live(Text(""), console=self.console, auto_refresh=False, transient=False)
            self._live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.__exit__(None, None, None)

    def __call__(self, tick: TickInfo) -> None:
        """Show one tick (rate-limited)."""
        s = tick.state
        self.last_line = (
            f"t {tick.t_s:7.1f} s  depth {s.z:6.2f} m  speed {s.speed:4.2f} m/s  "
            f"roll {math.degrees(s.phi):6.1f}  pitch {math.degrees(s.theta):6.1f}  "
            f"yaw {math.degrees(s.psi):7.1f} deg  depth margin {tick.depth_margin_m:6.2f} m"
            + ("  RECOVERING" if tick.recovering else "")
        )
        now = time.monotonic()
        if self._live is not None and now - self._last >= self._min_gap:
            self._last = now
            self._live.update(Text(self.last_line), refresh=True)
