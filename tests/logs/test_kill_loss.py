"""A dive's log loses at most 1 s of episode time to a SIGKILL, at any moment of the dive.

The log is written unbuffered, so the bytes in the file at a moment are exactly what a SIGKILL at
that moment leaves behind (``test_log_recover.py`` kills a real process). Here a real SIL dive is
flown through the episode manager, the file is copied after every control tick, and each copy is
recovered as ``hil review`` would.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import numpy as np

from firmware_iface.messages import ActuatorCommand
from hil.control.constant import ConstantController
from hil.episode.manager import TickInfo
from hil.episode.session import run_dive
from hil.logs import LogTruncated, read_episode
from hil.safety.config import load_envelope
from sim.sil_link import SilLink

MAX_LOSS_S = 1.0


def test_a_kill_after_any_tick_loses_at_most_a_second(tmp_path: Path) -> None:
    path = tmp_path / "dive.mcap"
    snapshots: list[tuple[float, bytes]] = []

    def copy_file(tick: TickInfo) -> None:
        snapshots.append((tick.t_s, path.read_bytes()))

    asyncio.run(run_dive(
        SilLink(seed=2, noise=0.001), ConstantController(ActuatorCommand(1500.0, 0.0, 0.0)), load_envelope(),
        rate_hz=10.0, duration_s=15.0, log_path=path, metadata={"test": "kill"}, on_tick=copy_file,
    ))  # fmt: skip
    assert len(snapshots) >= 140
    worst = 0.0
    for t_kill, data in snapshots:
        killed = tmp_path / "killed.mcap"
        killed.write_bytes(data)
        try:
            log = read_episode(killed)
            newest = float(np.max(log.commands_applied["t_s"], initial=0.0))
        except LogTruncated:
            newest = 0.0  # nothing recoverable: the dive is lost from its start
        worst = max(worst, t_kill - newest)
        assert t_kill - newest <= MAX_LOSS_S, f"a kill at t = {t_kill:.1f} s keeps commands up to {newest:.1f} s"
    assert worst > 0.0  # the copies were taken with a chunk open: the bound was really tested
