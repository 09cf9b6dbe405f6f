"""What ``hil review`` reports about an episode: duration, depth, events, tracking errors, cost.

Tracking errors come from three places, in this order of preference:

1. the task results written at close (keys naming an error: ``rmse_*``, ``*_error*``, ``iae_*``);
2. filtered telemetry against the targets in the episode metadata, ``metadata["targets"]``:
   a state key (``z``, ``psi``, ...; aliases ``depth``, ``heading``, ``yaw``, ``pitch``, ``roll``,
   ``speed``) mapped to a constant or to ``[[t_s, value], ...]`` breakpoints held until the next;
3. filtered telemetry against references in the controller internals named ``<key>_ref`` or
   ``<key>_d`` (Fossen's "desired": ``z_d``, ``psi_d``, ``u_d``, as the PID controllers log them).

Without filtered telemetry the raw readings stand in (``depth_m`` for z, ``yaw_rad`` for psi, ...).
Angle errors are wrapped to (-pi, pi].
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from firmware_iface.angles import wrap_angle
from hil.logs.reader import EpisodeLog, Event
from hil.logs.schemas import EXPECTED_METADATA, STATE_KEYS

ANGLE_KEYS = frozenset({"phi", "theta", "psi"})
_ALIASES = {"depth": "z", "depth_m": "z", "heading": "psi", "yaw": "psi", "pitch": "theta",
            "roll": "phi", "speed": "u", "surge": "u", "north": "x", "east": "y"}
_RAW_FOR_STATE = {"x": "north_m", "y": "east_m", "z": "depth_m", "phi": "roll_rad", "theta": "pitch_rad",
                  "psi": "yaw_rad", "u": "u_m_s", "v": "v_m_s", "w": "w_m_s", "p": "p_rad_s",
                  "q": "q_rad_s", "r": "r_rad_s"}
_ERROR_WORDS = ("rmse", "error", "iae", "ise", "mae")


@dataclass(frozen=True, slots=True)
class ErrorSeries:
    """A tracking error over time.

    Attributes:
        key: state key (``z``, ``psi``, ...).
        source: ``"targets"`` (metadata) or ``"internals"`` (``<key>_ref``).
        t_s: times, s.
        error: measured minus reference, in the state's unit (m, rad, m/s, rad/s).
    """

    key: str
    source: str
    t_s: np.ndarray
    error: np.ndarray

    @property
    def rms(self) -> float:
        e = self.error[np.isfinite(self.error)]
        return float(np.sqrt(np.mean(e**2))) if e.size else math.nan

    @property
    def max_abs(self) -> float:
        e = self.error[np.isfinite(self.error)]
        return float(np.max(np.abs(e))) if e.size else math.nan

    @property
    def final(self) -> float:
        e = self.error[np.isfinite(self.error)]
        return float(e[-1]) if e.size else math.nan


@dataclass(frozen=True)
class EpisodeSummary:
    """The numbers of ``hil review``.

    Attributes:
        duration_s: first to last message, s.
        max_depth_m: deepest point (filtered z, else raw depth), m; None without depth data.
        message_counts: messages per topic.
        events: every event; ``events_by_level`` counts them by level name.
        tracking: error series computed from targets or references.
        result_errors: error figures found in the results metadata.
        cost: ``results["cost"]`` (or the only ``*cost*`` result); None if absent.
        stage_cost_sum: sum of the ``cost`` controller internal, if logged.
        metadata, results: as logged.
        recovered: the log was recovered from a killed writer.
        missing_metadata: expected metadata names that are absent (``controller/policy``).
    """

    duration_s: float
    max_depth_m: float | None
    message_counts: dict[str, int]
    events: tuple[Event, ...]
    events_by_level: dict[str, int]
    tracking: tuple[ErrorSeries, ...]
    result_errors: dict[str, Any]
    cost: float | None
    stage_cost_sum: float | None
    metadata: dict[str, Any]
    results: dict[str, Any]
    recovered: bool
    missing_metadata: tuple[str, ...] = ()


def summarize(log: EpisodeLog) -> EpisodeSummary:
    """Compute the review numbers of an episode."""
    results = dict(log.results)
    cost_keys = [k for k in results if "cost" in k.lower() and _is_number(results[k])]
    cost = results.get("cost") if _is_number(results.get("cost")) else (
        results[cost_keys[0]] if len(cost_keys) == 1 else None)
    internals_cost = log.controller_internals.get("cost")
    stage = None
    if internals_cost is not None and internals_cost.dtype.kind == "f" and internals_cost.size:
        stage = float(np.nansum(internals_cost))
    return EpisodeSummary(
        duration_s=log.duration_s,
        max_depth_m=_max_depth(log),
        message_counts=dict(log.message_counts),
        events=log.events,
        events_by_level=dict(Counter(e.level.name for e in log.events)),
        tracking=tuple(tracking_errors(log)),
        result_errors={k: v for k, v in results.items() if any(w in k.lower() for w in _ERROR_WORDS)},
        cost=None if cost is None else float(cost),
        stage_cost_sum=stage,
        metadata=dict(log.metadata),
        results=results,
        recovered=log.recovered,
        missing_metadata=tuple("/".join(group) for group in EXPECTED_METADATA
                               if not any(name in log.metadata for name in group)),
    )


def state_series(log: EpisodeLog, key: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(t_s, values) of a state key from filtered telemetry, else from the raw reading."""
    nav = log.telemetry_filtered
    if key in nav and nav[key].size and nav[key].dtype.kind == "f":
        return nav["t_s"], nav[key]
    raw = _RAW_FOR_STATE.get(key)
    if raw and log.telemetry_raw[raw].size:
        return log.telemetry_raw["t_s"], log.telemetry_raw[raw]
    return None


def tracking_errors(log: EpisodeLog) -> list[ErrorSeries]:
    """Error series from the metadata targets, then from ``<key>_ref``/``<key>_d`` internals for
    the other keys."""
    out: list[ErrorSeries] = []
    targets = log.metadata.get("targets")
    if isinstance(targets, Mapping):
        for name, spec in targets.items():
            key = _ALIASES.get(str(name), str(name))
            series = state_series(log, key) if key in STATE_KEYS else None
            ref = _reference(spec, series[0]) if series else None
            if series is not None and ref is not None:
                out.append(ErrorSeries(key, "targets", series[0], _error(key, series[1], ref)))
    done = {s.key for s in out}
    internals = log.controller_internals
    for key in STATE_KEYS:
        name = next((n for n in (f"{key}_ref", f"{key}_d") if n in internals), None)
        if key in done or name is None or internals[name].dtype.kind != "f":
            continue
        series = state_series(log, key)
        if series is None or not internals["t_s"].size:
            continue
        ref = _hold(internals["t_s"], internals[name], series[0])
        out.append(ErrorSeries(key, "internals", series[0], _error(key, series[1], ref)))
    return out


def display_unit(key: str) -> tuple[float, str]:
    """(scale, unit) to show a state key's values: angles in degrees, the rest in SI."""
    if key in ANGLE_KEYS:
        return 180.0 / math.pi, "deg"
    if key in ("p", "q", "r"):
        return 180.0 / math.pi, "deg/s"
    return 1.0, ("m" if key in ("x", "y", "z") else "m/s")


def _reference(spec: Any, t_s: np.ndarray) -> np.ndarray | None:
    """A target (constant or breakpoints) evaluated at ``t_s``; None if it is neither."""
    if _is_number(spec):
        return np.full(t_s.shape, float(spec))
    try:
        points = np.asarray(spec, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if points.ndim != 2 or points.shape[1] != 2 or not len(points):
        return None
    order = np.argsort(points[:, 0], kind="stable")
    return _hold(points[order, 0], points[order, 1], t_s)


def _hold(t_ref: np.ndarray, values: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """Zero-order hold of (t_ref, values) at t_s; NaN before the first reference."""
    idx = np.searchsorted(t_ref, t_s, side="right") - 1
    out = np.where(idx >= 0, values[np.clip(idx, 0, None)], np.nan)
    return out.astype(np.float64)


def _error(key: str, measured: np.ndarray, reference: np.ndarray) -> np.ndarray:
    e = measured - reference
    if key in ANGLE_KEYS:
        e = wrap_angle(e)  # a heading 359 deg vs 1 deg is 2 deg off
    return e


def _max_depth(log: EpisodeLog) -> float | None:
    series = state_series(log, "z")
    if series is None or not np.isfinite(series[1]).any():
        return None
    return float(np.nanmax(series[1]))


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)
