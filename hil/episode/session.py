"""One dive with its log: the glue between the episode manager and the MCAP episode log."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol

from firmware_iface.link import Link
from hil.control.base import Controller
from hil.episode.manager import EpisodeManager, TickInfo
from hil.episode.states import EpisodeResult
from hil.logs.sink import MessageSink
from hil.logs.writer import EpisodeLogWriter
from hil.navigation.ekf import NavigationFilter, NavNoise
from hil.navigation.raw import RawNavigator
from hil.safety.config import EnvelopeConfig
from hil.safety.envelope import SafetyEnvelope



class Scene(Protocol):
    """Something the dive's log carries beside the episode (``hil.foxglove.dive_scene.DiveScene``):
    written at the start, then fed every tick."""

    def start(self, log: EpisodeLogWriter) -> None:
        """Write what is known before the first tick (channels, static messages)."""
        ...

    def on_tick(self, tick: TickInfo) -> None:
        """One control tick's messages."""
        ...

Metrics = Callable[[EpisodeResult], Mapping[str, Any]]


def config_hash(config: EnvelopeConfig) -> str:
    """Short SHA-256 of an envelope config (so a log names exactly which limits applied)."""
    return hashlib.sha256(json.dumps(config.as_dict(), sort_keys=True).encode()).hexdigest()[:16]


async def run_dive(
    link: Link,
    controller: Controller,
    envelope: EnvelopeConfig,
    *,
    rate_hz: float,
    duration_s: float,
    log_path: Path | None,
    metadata: Mapping[str, Any],
    nav_noise: NavNoise | None = None,
    metrics: Metrics | None = None,
    on_tick: Callable[[TickInfo], None] | None = None,
    position_guess: tuple[float, float] = (0.0, 0.0),
    raw_navigation: bool = False,
    scene: Scene | None = None,
    sink: MessageSink | None = None,
) -> EpisodeResult:
    """Run one episode and log it to ``log_path`` (MCAP), with results in the log's metadata.

    Args:
        metrics: computes task results (arrival time, RMSE, ...) from the episode's result; they
            go into the log's results metadata beside the outcome and loop timing.
        raw_navigation: controllers see the raw readings (no observer) instead of the filter.
        scene: the dive's Foxglove scene (``hil.foxglove.dive_scene``), written into the log.
        sink: also hands every logged message to this sink (the live Foxglove server).

    Raises:
        asyncio.CancelledError: after the safe state was commanded and the log closed.
    """
    meta = {
        **metadata,
        "link_url": link.url,
        "rate_hz": rate_hz,
        "duration_s": duration_s,
        "envelope": envelope.as_dict(),
        "envelope_hash": config_hash(envelope),
        "navigation": "raw" if raw_navigation else "ekf",
    }
    manager = EpisodeManager(
        link, controller, SafetyEnvelope(envelope), RawNavigator() if raw_navigation else NavigationFilter(nav_noise),
        rate_hz=rate_hz,
        duration_s=duration_s, on_tick=on_tick, position_guess=position_guess,
    )  # fmt: skip
    writer = EpisodeLogWriter(log_path, meta, sink=sink) if log_path is not None else None
    manager.log = writer
    if scene is not None and writer is not None:
        scene.start(writer)
        manager.on_tick = _both(scene.on_tick, on_tick)
    try:
        result = await manager.run()
    finally:
        # Also on cancellation: whatever the manager got to, the results say how it ended.
        if writer is not None:
            writer.set_results(summarise(manager.result, metrics))
            writer.close()
    return result


def _both(first: Callable[[TickInfo], None], then: Callable[[TickInfo], None] | None) -> Callable[[TickInfo], None]:
    if then is None:
        return first

    def both(tick: TickInfo) -> None:
        first(tick)
        then(tick)

    return both


def summarise(result: EpisodeResult, metrics: Metrics | None = None) -> dict[str, Any]:
    """The results metadata of an episode: outcome, abort, timing, and the task metrics."""
    out: dict[str, Any] = {
        "outcome": result.outcome.value,
        "reason": result.reason,
        "aborted": result.abort is not None or result.outcome.value in ("aborted", "cancelled"),
        "abort_limit": result.abort.limit if result.abort else None,
        "duration_s": result.duration_s,
        "ticks": result.ticks,
        "late_ticks": result.late_ticks,
        "jitter_p50_s": result.jitter_p50_s,
        "jitter_p99_s": result.jitter_p99_s,
        "envelope_events": len(result.events),
        "safe_commanded": result.safe_commanded,
        "navigation_rejections": result.navigation_rejections,
    }
    if metrics is not None and result.trajectory:
        for key, value in metrics(result).items():
            out[key] = None if isinstance(value, float) and not math.isfinite(value) else value
    return out


def result_dict(result: EpisodeResult) -> dict[str, Any]:
    """A JSON-able dict of the whole result (without the trajectory)."""
    d = dataclasses.asdict(result)
    d.pop("trajectory")
    d["outcome"] = result.outcome.value
    return d
