"""Every event of a wall-clock dive is stamped in episode time, from the first one on.

A wall-clock link's clock has an arbitrary origin (the host's monotonic clock: minutes or days
since boot). The clock here puts that origin 10,000 s back, so a stamp taken on the raw clock
shows at once instead of depending on the machine's uptime.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

from firmware_iface.clock import MonotonicClock
from firmware_iface.messages import ActuatorCommand
from hil.control.constant import ConstantController
from hil.episode.session import run_dive
from hil.logs import read_episode
from hil.safety.config import load_envelope
from sim.sil_link import SilLink


class _FarOriginClock(MonotonicClock):
    def now(self) -> float:
        return super().now() + 10_000.0


def test_a_wall_clock_dive_logs_every_event_in_episode_time(tmp_path: Path) -> None:
    link = SilLink(realtime=True, speed=1.0)
    link.clock = _FarOriginClock()
    path = tmp_path / "dive.mcap"
    duration = 0.6
    result = asyncio.run(run_dive(
        link, ConstantController(ActuatorCommand(1000.0, 0.0, 0.0)), load_envelope().with_limits(safe_hold_s=0.0),
        rate_hz=10.0, duration_s=duration, log_path=path, metadata={},
    ))  # fmt: skip
    log = read_episode(path)
    [preflight] = [e for e in log.events if "idle -> preflight" in e.message]
    assert preflight.t_s == 0.0
    assert max(e.t_s for e in log.events) < duration + 1.0
    assert log.duration_s < duration + 1.0
    assert result.duration_s < duration + 1.0
