"""Training data from dive logs: (x_t, u_t, x_t+1) transitions of the learned state features.

Each tick of a learning dive logs the features ``x.<name>`` in the controller internals, and the
command the envelope let through on ``/command/applied`` at the same time stamp. The action the
model learns from is that *applied* command (what the vehicle really got), normalised.

The measured features are smoothed before they become transitions (Savitzky-Golay, zero phase,
over ``spec.smoothing_s``): at the paper's noise (variance 0.005 on every sensor) the noise of one
0.2 s step is several times the dynamics' own change, and a GP on raw steps learns mostly noise
(held-out SMSE near 1). Offline, between dives, the whole log is there to smooth; the policy
itself still flies on the causal navigation filter.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.signal import savgol_filter

from firmware_iface.angles import wrap_angle
from hil.learning.spec import (
    LearningSpec,
    integral_columns,
    is_computed,
    memory_columns,
    saturating_cost,
)
from hil.logs import EpisodeLog, LogError, read_episode
from hil.navstate import NavState


@dataclass(frozen=True)
class EpisodeData:
    """One logged episode's contribution.

    Attributes:
        path: the log.
        states: (T, D) features per tick; actions: (T, F) normalised applied actions.
        transitions: usable (x, u, x') pairs (consecutive ticks, both finite).
        recovered: the log was recovered from a killed dive (it contributes what it holds).
        aborted: the episode ended by an envelope abort or crash.
        note: a line on what was used.
        residual_var: (D,) mean square of the measured features minus their smoothed values: the
            noise the policy flies on that the model's data does not carry (0 unsmoothed or unlogged).
    """

    path: Path
    states: np.ndarray
    actions: np.ndarray
    transitions: int
    recovered: bool
    aborted: bool
    note: str
    residual_var: np.ndarray | None = None


def episode_data(path: Path, spec: LearningSpec, *, smooth: bool = True) -> EpisodeData:
    """Features and applied actions of one learning dive (features smoothed unless ``smooth=False``).

    Raises:
        LogError: the log cannot be read even with recovery.
    """
    log = read_episode(path)
    internals = log.controller_internals
    columns = _feature_columns(log, spec)
    if columns is None:
        return EpisodeData(path, np.zeros((0, spec.state_dim)), np.zeros((0, spec.action_dim)), 0, log.recovered,
                           bool(log.results.get("aborted", False)), "no learning features logged (not a learning dive)")
    t_x = np.asarray(internals["t_s"])
    applied = log.commands_applied
    # Join on the tick's time stamp: the safe-state commands after the episode have no features.
    index = {float(t): i for i, t in enumerate(np.asarray(applied["t_s"]))}
    rows = [(i, index[float(t)]) for i, t in enumerate(t_x) if float(t) in index]
    xi = np.array([r[0] for r in rows], dtype=int)
    ui = np.array([r[1] for r in rows], dtype=int)
    states = np.stack([columns[n][xi] for n in spec.state_names], axis=1) if rows else np.zeros((0, spec.state_dim))
    actions = spec.actions.from_columns({k: np.asarray(v)[ui] for k, v in applied.items()}) if rows else np.zeros((0, spec.action_dim))
    if len(actions):
        # The vehicle got the envelope's applied command, not the request: that is the memory the
        # dynamics depend on.
        for name, col in memory_columns(actions, spec).items():
            states[:, spec.state_names.index(name)] = col
    _fill_integrals(states, spec)
    residual = np.zeros(spec.state_dim)
    if smooth:
        raw, states = states, smooth_features(states, spec)
        diff = raw - states
        for i in spec.angle_indices:
            diff[:, i] = wrap_angle(diff[:, i])
        finite = np.isfinite(diff).all(axis=1)
        if finite.any():
            residual = np.mean(diff[finite] ** 2, axis=0)
        # From the features the model learns from: the integrators' step is then exactly the one
        # the rollout takes (the flight's integral of the raw error differs by the smoothing's residual).
        _fill_integrals(states, spec)
    ok = np.isfinite(states).all(axis=1) & np.isfinite(actions).all(axis=1)
    n = int(np.sum(ok[:-1] & ok[1:])) if len(ok) > 1 else 0
    aborted = bool(log.results.get("aborted", False)) if log.results else True
    note = f"{n} transitions" + (" (recovered after a kill: what the log holds)" if log.recovered else "")
    if aborted:
        note += f"; ended by {log.results.get('abort_limit') or 'an abort'}" if log.results else "; no results (killed)"
    return EpisodeData(path, states, actions, n, log.recovered, aborted, note, residual)


def _fill_integrals(states: np.ndarray, spec: LearningSpec) -> None:
    for name, col in integral_columns(states, spec).items():
        states[:, spec.state_names.index(name)] = col


def measurement_noise(infos: list[EpisodeData]) -> np.ndarray | None:
    """Per-feature variance of the measurement noise the model's smoothed data leaves out, pooled over
    the episodes by their ticks (each ``residual_var``); None when no episode measured it.

    The policy acts on the navigation filter's unsmoothed output. Savitzky-Golay residuals slightly
    underestimate white noise (by its centre tap, a quarter at 9 ticks); kept as measured.
    """
    parts = [(len(i.states), i.residual_var) for i in infos if i.residual_var is not None and len(i.states)]
    if not parts:
        return None
    n = np.array([p[0] for p in parts], float)
    return np.sum(n[:, None] * np.stack([p[1] for p in parts]), axis=0) / n.sum()


def _feature_columns(log: EpisodeLog, spec: LearningSpec) -> dict[str, np.ndarray] | None:
    """Each learned feature per controller tick, or None when the log cannot provide them all.

    A learning dive logs ``x.<name>``. Any other dive (the PID baseline) is a real dive of the same
    vehicle: its guidance errors are the policy's guidance replayed on its filtered navigation state
    (:func:`replayed_errors`), and state fields (``q``, ``z``...) are that state at the tick's time
    stamp. ``prev.``/``lag.`` features are filled in from the applied commands by the caller.
    """
    internals = log.controller_internals
    if not internals or "t_s" not in internals:
        return None
    t_x = np.asarray(internals["t_s"], float)
    filtered = log.telemetry_filtered
    at = {float(t): i for i, t in enumerate(np.asarray(filtered.get("t_s", []), float))}
    learning = any(k.startswith("x.") for k in internals)
    errors = {} if learning else replayed_errors(log, spec, t_x, at)
    out: dict[str, np.ndarray] = {}
    for name in spec.state_names:
        if is_computed(name):
            out[name] = np.full(len(t_x), np.nan)
        elif f"x.{name}" in internals:
            out[name] = np.asarray(internals[f"x.{name}"], float)
        elif name in errors:
            out[name] = errors[name]
        elif name in filtered:
            col = np.asarray(filtered[name], float)
            out[name] = np.array([col[at[float(t)]] if float(t) in at else np.nan for t in t_x])
        else:
            return None
    return out


def replayed_errors(log: EpisodeLog, spec: LearningSpec, t_s: np.ndarray,
                    at: dict[float, int]) -> dict[str, np.ndarray]:
    """The policy state's guidance errors at times ``t_s`` of a dive another controller flew: the
    policy's guidance on the dive's course (its ``phase``), stepped through the dive's filtered
    navigation state (NaN at a tick without one; empty without a filtered state). ``at``: the
    filtered state's row by time stamp.

    Not the controller's own internals of the same name: a baseline may define them otherwise (the
    depth PID's ``e_theta`` is against its depth loop's pitch demand, the guidance's against the
    elevation toward the target), and the path's policy guidance may have its own LOS gains.
    """
    filtered = log.telemetry_filtered
    if not all(k in filtered for k in ("t_s", *NavState.FIELDS)):
        return {}
    names = [n for n in spec.state_names if n in spec.scenario.task.guidance_states]
    guidance = spec.scenario.make_guidance(str((log.metadata or {}).get("phase") or "test"), for_policy=True)
    guidance.reset()
    rows = np.column_stack([np.asarray(filtered[k], float) for k in NavState.FIELDS])
    out = {n: np.full(len(t_s), np.nan) for n in names}
    for j, t in enumerate(np.asarray(t_s, float)):
        i = at.get(float(t))
        if i is None:
            continue
        errors = guidance.update(float(t), NavState.from_array(rows[i])).errors()
        for n in names:
            out[n][j] = errors[n]
    return out


def smooth_features(states: np.ndarray, spec: LearningSpec) -> np.ndarray:
    """Zero-phase Savitzky-Golay smoothing (quadratic, ``spec.smoothing_s`` wide) of measured features.

    ``prev.``/``lag.``/``int.`` entries are computed, not measured, and stay as they are; angle errors are unwrapped
    before and wrapped after. Each finite run of at least a window's length is smoothed on its own
    (a NaN tick splits runs); shorter runs are left raw. ``smoothing_s <= 0`` turns it off.
    """
    window = round(spec.smoothing_s / spec.dt_s) | 1  # odd number of ticks
    out = np.array(states, float, copy=True)
    if window < 5 or len(out) < window:
        return out
    ok = np.isfinite(out).all(axis=1)
    edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(int), 0]))
    for start, stop in zip(edges[::2], edges[1::2]):
        if stop - start < window:
            continue
        for i, name in enumerate(spec.state_names):
            if is_computed(name):
                continue
            col = out[start:stop, i]
            angle = i in spec.angle_indices
            smooth = savgol_filter(np.unwrap(col) if angle else col, window, 2, mode="interp")
            out[start:stop, i] = wrap_angle(smooth) if angle else smooth
    return out


def transitions(data: EpisodeData, spec: LearningSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X, U, X') of one episode; angle differences across the wrap are unwrapped in X'."""
    x, u = data.states, data.actions
    ok = np.isfinite(x).all(axis=1) & np.isfinite(u).all(axis=1)
    pair = ok[:-1] & ok[1:]
    x0, u0, x1 = x[:-1][pair], u[:-1][pair], x[1:][pair].copy()
    for i in spec.angle_indices:
        # A heading error that jumps across +/-pi changed by the small wrapped amount, not 2 pi.
        x1[:, i] = x0[:, i] + wrap_angle(x1[:, i] - x0[:, i])
    return x0, u0, x1


def run_dataset(paths: list[Path], spec: LearningSpec, *, max_per_log: int | None = None, head: int | None = None,
                ) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], list[EpisodeData]]:
    """All transitions of a run's dives, and what each log contributed.

    ``max_per_log``: keep at most this many transitions of each log, evenly spread over it (a long
    test dive would otherwise outnumber every learning dive in the model's data). ``head``: keep
    only each log's first this many transitions.
    Unreadable logs are reported (note) and skipped, never fatal.
    """
    xs, us, ys, infos = [], [], [], []
    for path in paths:
        try:
            data = episode_data(path, spec)
        except LogError as exc:
            infos.append(EpisodeData(path, np.zeros((0, spec.state_dim)), np.zeros((0, spec.action_dim)), 0, False, True,
                                     f"unreadable, skipped: {exc}"))
            continue
        infos.append(data)
        x0, u0, x1 = transitions(data, spec)
        if head is not None:
            x0, u0, x1 = x0[:head], u0[:head], x1[:head]
        if max_per_log is not None and len(x0) > max_per_log:
            keep = np.linspace(0, len(x0) - 1, max_per_log).round().astype(int)
            x0, u0, x1 = x0[keep], u0[keep], x1[keep]
        xs.append(x0)
        us.append(u0)
        ys.append(x1)
    if not xs:
        empty = np.zeros((0, spec.state_dim))
        return (empty, np.zeros((0, spec.action_dim)), empty), infos
    return (np.concatenate(xs), np.concatenate(us), np.concatenate(ys)), infos


PID_MODEL_HORIZONS = 2
"""Training horizons of the PID baseline dive's start that enter the dynamics model."""


@dataclass(frozen=True)
class TrainingData:
    """What a campaign's training learns from, read from its run directory.

    Attributes:
        transitions: (x, u, x') of the learning dives, then of the policies' test dives (a training
            horizon's worth of each), then of the PID baseline's first ``PID_MODEL_HORIZONS`` horizons.
        dives: the learning dives' logs (their transitions come first, in log order).
        infos: every log used, the learning dives first.
        pid_head: the PID baseline's part of ``transitions`` (None without a baseline).
        cruise: the PID baseline's states past one training horizon (None without a baseline).
    """

    transitions: tuple[np.ndarray, np.ndarray, np.ndarray]
    dives: list[EpisodeData]
    infos: list[EpisodeData]
    pid_head: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    cruise: np.ndarray | None

    @property
    def starts(self) -> np.ndarray:
        """The learning dives' first states (N, D)."""
        return np.array([i.states[0] for i in self.dives if len(i.states)])


def training_data(root: Path, spec: LearningSpec, *, before: int | None = None) -> TrainingData:
    """The transitions a training in run directory ``root`` learns from (``before``: only the dives
    with an index below it, as a training at that point of the campaign saw them)."""
    def logs(pattern: str) -> list[Path]:
        return [p for p in sorted(root.glob(pattern)) if before is None or int(p.name.split("-")[0]) < before]

    data, dives = run_dataset(logs("episodes/*.mcap"), spec)
    infos = list(dives)
    pid_log = root / "tests" / "pid.mcap"
    # read once: the model learns from its head, the cruise start is its tail
    pid_run = run_dataset([pid_log], spec) if pid_log.exists() else None
    pid_head = None if pid_run is None else tuple(a[:PID_MODEL_HORIZONS * spec.horizon] for a in pid_run[0])
    # The learned policies' test dives are real transitions too, and the only ones from the cruise
    # regime (the training window starts slow): the model learns from them, a training horizon's
    # worth of each, so that they do not drown the learning dives.
    parts = [run_dataset(logs("tests/*-policy.mcap"), spec, max_per_log=spec.horizon)]
    if pid_run is not None:
        # The PID baseline is a real dive of the same vehicle, the only one that leaves the surface
        # and reaches cruise before any policy does: its first training horizons (start, dive,
        # acceleration) teach the model how the fins act at speed.
        parts.append((pid_head, pid_run[1]))
    for more, more_infos in parts:
        data = tuple(np.concatenate([a, b]) for a, b in zip(data, more))  # type: ignore[assignment]
        infos += more_infos
    cruise = None if pid_run is None else pid_run[0][0][spec.horizon:]
    return TrainingData(data, dives, infos, pid_head, cruise)  # type: ignore[arg-type]


def flown_cost(data: EpisodeData, spec: LearningSpec, *, aborted: bool) -> float | None:
    """The saturating cost a dive really flew over the training horizon (None without two ticks);
    an aborted dive pays the full per-step cost for the steps it did not fly."""
    if len(data.states) < 2:
        return None
    flown = data.states[1 : spec.horizon + 1]
    cost = float(np.sum(saturating_cost(flown, spec)))
    return cost + float(spec.horizon - len(flown)) if aborted else cost
