"""Review plots of an episode as PNG files: 3D path, depth, attitude, commands, errors.

Figures are made with ``matplotlib.figure.Figure`` on the Agg canvas, never through pyplot, so
no global backend is switched and nothing needs a display.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from firmware_iface.angles import wrap_angle
from hil.logs.reader import EpisodeLog
from hil.logs.schemas import LogLevel
from hil.logs.summary import ErrorSeries, display_unit, state_series, tracking_errors

PLOT_NAMES: tuple[str, ...] = ("path3d", "depth", "attitude", "commands", "errors")
"""Stems of the PNG files :func:`write_plots` writes, in order."""

_DPI = 100
_EVENT_COLOURS = {LogLevel.WARNING: "tab:orange", LogLevel.ERROR: "tab:red", LogLevel.FATAL: "black"}


def write_plots(log: EpisodeLog, out_dir: str | pathlib.Path, *, prefix: str = "") -> list[pathlib.Path]:
    """Write the five review plots into ``out_dir`` (created if needed).

    Args:
        log: the episode.
        out_dir: output folder.
        prefix: put before each file name (e.g. the log's stem and ``_``).

    Returns:
        The paths written, in the order of :data:`PLOT_NAMES`.
    """
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures(log):
        path = out / f"{prefix}{name}.png"
        fig.savefig(path)
        paths.append(path)
    return paths


def figures(log: EpisodeLog) -> list[tuple[str, Figure]]:
    """The five review figures, by the names of :data:`PLOT_NAMES` (for files or an HTML report)."""
    out = []
    for name, make in zip(PLOT_NAMES, (_path3d, _depth, _attitude, _commands, _errors)):
        fig = Figure(figsize=(10, 6.5), dpi=_DPI, layout="constrained")
        FigureCanvasAgg(fig)
        make(fig, log)
        out.append((name, fig))
    return out


def _title(fig: Figure, log: EpisodeLog, what: str) -> None:
    scenario = log.metadata.get("scenario", "")
    tag = " (recovered)" if log.recovered else ""
    fig.suptitle(f"{what}: {log.path.name}{tag}" + (f" - {scenario}" if scenario else ""))


def _no_data(ax, text: str = "no data logged") -> None:
    put = getattr(ax, "text2D", ax.text)  # 3-D axes place text in axes coordinates with text2D
    put(0.5, 0.5, text, ha="center", va="center", transform=ax.transAxes, color="grey")


def _events(ax, log: EpisodeLog) -> None:
    """Mark warnings and worse as vertical lines, so interventions line up with the traces."""
    for ev in log.events:
        colour = _EVENT_COLOURS.get(ev.level)
        if colour:
            ax.axvline(ev.t_s, color=colour, alpha=0.35, linewidth=0.8)


def _path3d(fig: Figure, log: EpisodeLog) -> None:
    import mpl_toolkits.mplot3d  # noqa: F401 - registers the 3d projection

    ax = fig.add_subplot(projection="3d")
    x, y, z = _position(log)
    if x.size:
        ax.plot(y, x, z, color="tab:blue", linewidth=1.2, label="path")
        ax.scatter([y[0]], [x[0]], [z[0]], color="tab:green", label="start")
        ax.scatter([y[-1]], [x[-1]], [z[-1]], color="tab:red", label="end")
        ax.legend(loc="upper left")
    else:
        _no_data(ax)
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    ax.set_zlabel("depth z [m]")
    ax.invert_zaxis()  # NED: z down, so the surface is on top
    _title(fig, log, "Path (NED)")


def _position(log: EpisodeLog) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    for cols in (log.pose, log.telemetry_filtered):
        if cols.get("x") is not None and cols["x"].size:
            return cols["x"], cols["y"], cols["z"]
    raw = log.telemetry_raw
    keep = np.isfinite(raw["north_m"]) & np.isfinite(raw["east_m"]) & np.isfinite(raw["depth_m"])
    return raw["north_m"][keep], raw["east_m"][keep], raw["depth_m"][keep]


def _depth(fig: Figure, log: EpisodeLog) -> None:
    ax = fig.add_subplot()
    drawn = _line(ax, log.telemetry_raw["t_s"], log.telemetry_raw["depth_m"], ".", label="raw depth", ms=2, alpha=0.6)
    drawn |= _line(ax, log.telemetry_filtered["t_s"], log.telemetry_filtered["z"], "-", label="filtered z")
    for series in tracking_errors(log):
        if series.key == "z":
            ref = state_series(log, "z")
            if ref is not None:
                drawn |= _line(ax, series.t_s, ref[1] - series.error, "--", label=f"target ({series.source})", color="k")
    if not drawn:
        _no_data(ax)
    _events(ax, log)
    ax.invert_yaxis()
    ax.set_xlabel("t [s]")
    ax.set_ylabel("depth [m]")
    ax.grid(True, alpha=0.3)
    if drawn:
        ax.legend(loc="best")
    _title(fig, log, "Depth")


def _attitude(fig: Figure, log: EpisodeLog) -> None:
    axes = fig.subplots(3, 1, sharex=True)
    raw, nav = log.telemetry_raw, log.telemetry_filtered
    for ax, raw_key, key, label in zip(axes, ("roll_rad", "pitch_rad", "yaw_rad"), ("phi", "theta", "psi"),
                                       ("roll phi", "pitch theta", "yaw psi")):
        drawn = _line(ax, raw["t_s"], np.degrees(raw[raw_key]), ".", label="raw", ms=2, alpha=0.6)
        drawn |= _line(ax, nav["t_s"], np.degrees(nav[key]), "-", label="filtered")
        if not drawn:
            _no_data(ax)
        else:
            ax.legend(loc="upper right")
        _events(ax, log)
        ax.set_ylabel(f"{label} [deg]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    _title(fig, log, "Attitude")


def _commands(fig: Figure, log: EpisodeLog) -> None:
    axes = fig.subplots(3, 1, sharex=True)
    req, app, raw = log.commands_requested, log.commands_applied, log.telemetry_raw
    for ax, key, label, scale in zip(axes, ("propeller_rpm", "rudder_rad", "elevator_rad"),
                                     ("propeller [rpm]", "rudder [deg]", "elevator [deg]"),
                                     (1.0, 180 / math.pi, 180 / math.pi)):
        drawn = _line(ax, req["t_s"], req[key] * scale, "--", label="requested", drawstyle="steps-post")
        drawn |= _line(ax, app["t_s"], app[key] * scale, "-", label="applied (after envelope)", drawstyle="steps-post")
        drawn |= _line(ax, raw["t_s"], raw[key] * scale, ":", label="feedback", alpha=0.7)
        _shade_limited(ax, req, app, key)
        if not drawn:
            _no_data(ax)
        else:
            ax.legend(loc="upper right", fontsize="small")
        _events(ax, log)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    _title(fig, log, "Commands")


def _shade_limited(ax, req: dict, app: dict, key: str) -> None:
    """Shade where the envelope let through less than was asked (a clamp, a rate limit, a recovery)."""
    t = np.asarray(app["t_s"], float)
    if not t.size or len(req["t_s"]) != t.size:
        return
    limited = np.abs(np.asarray(req[key], float) - np.asarray(app[key], float)) > 1e-6 * max(1.0, float(np.nanmax(np.abs(req[key]))))
    if limited.any():
        ax.fill_between(t, 0, 1, where=limited, step="post", color="tab:red", alpha=0.12,
                        transform=ax.get_xaxis_transform(), label="limited by the envelope")


def _errors(fig: Figure, log: EpisodeLog) -> None:
    series: Sequence[ErrorSeries] = tracking_errors(log)
    if not series:
        # No targets: show the filter residuals (raw minus filtered) instead of an empty figure.
        series = _residuals(log)
        what = "Filter residuals (raw - filtered; no targets logged)"
    else:
        what = "Tracking errors"
    if not series:
        _no_data(fig.add_subplot(), "no targets, references or filtered telemetry logged")
        _title(fig, log, "Errors")
        return
    axes = np.atleast_1d(fig.subplots(len(series), 1, sharex=True, squeeze=False)[:, 0])
    for ax, s in zip(axes, series):
        scale, unit = display_unit(s.key)
        ax.plot(s.t_s, s.error * scale, "-", linewidth=1.0)
        ax.axhline(0.0, color="grey", linewidth=0.6)
        _events(ax, log)
        ax.set_ylabel(f"e_{s.key} [{unit}]")
        ax.set_title(f"{s.key} ({s.source}): RMS {s.rms * scale:.3g} {unit}, max |e| {s.max_abs * scale:.3g} {unit}",
                     fontsize="small")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    _title(fig, log, what)


def _residuals(log: EpisodeLog) -> list[ErrorSeries]:
    raw, nav = log.telemetry_raw, log.telemetry_filtered
    if not raw["t_s"].size or not nav["t_s"].size:
        return []
    out = []
    for key, raw_key in (("z", "depth_m"), ("theta", "pitch_rad"), ("psi", "yaw_rad")):
        idx = np.clip(np.searchsorted(nav["t_s"], raw["t_s"], side="right") - 1, 0, None)
        e = raw[raw_key] - nav[key][idx]
        if key == "psi" or key == "theta":
            e = wrap_angle(e)
        out.append(ErrorSeries(key, "raw - filtered", raw["t_s"], e))
    return out


def _line(ax, t: np.ndarray, y: np.ndarray, fmt: str, **kw) -> bool:
    """Plot when there is something finite to plot; True if drawn."""
    if not t.size or not np.isfinite(y).any():
        return False
    ax.plot(t, y, fmt, linewidth=1.0, **kw)
    return True
