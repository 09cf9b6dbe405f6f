"""Loop timing: wake-up lateness (jitter) and late ticks of a fixed-rate loop."""

from __future__ import annotations

import numpy as np


class LoopTimer:
    """Collects how late each tick woke up, s."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.lateness: list[float] = []
        self.late_ticks = 0
        self.skipped_ticks = 0

    def record(self, lateness_s: float) -> None:
        """One tick woke ``lateness_s`` after its scheduled time (>= 0)."""
        self.lateness.append(lateness_s)
        if lateness_s > 0.5 * self.period_s:
            self.late_ticks += 1

    def percentile(self, q: float) -> float:
        """The q-th percentile of the lateness, s (0 with no ticks)."""
        return float(np.percentile(self.lateness, q)) if self.lateness else 0.0
