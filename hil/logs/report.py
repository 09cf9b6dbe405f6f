"""One self-contained HTML report per dive: metadata, results, events and plots embedded as PNG.

In the spirit of PX4's Flight Review, but a single file that opens in a browser with no network:
no script, no external style sheet, every figure a ``data:`` URI. The figures are the review plots
(``hil.logs.plots``) plus envelope margins, loop timing and link health, and the navigation
filter's residuals with its rejected readings.
"""

from __future__ import annotations

import base64
import html
import io
import json
from collections.abc import Callable, Iterable
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hil.logs.plots import figures
from hil.logs.reader import EpisodeLog

STYLE = """body{font-family:sans-serif;margin:1.5em;max-width:1100px}table{border-collapse:collapse;margin:.5em 0}
td,th{border:1px solid #ccc;padding:2px 8px;text-align:left;font-size:90%}th{background:#eee}
img{max-width:100%;border:1px solid #ddd;margin:.3em 0}h2{border-bottom:1px solid #aaa}
.warning{background:#fff3cd}.error,.fatal{background:#f8d7da}pre{font-size:85%;white-space:pre-wrap}"""


def png(fig: Figure) -> str:
    """A figure as a ``data:image/png`` URI."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def new_figure(rows: int = 1) -> tuple[Figure, Any]:
    """A figure on the Agg canvas with ``rows`` stacked axes."""
    fig = Figure(figsize=(10, 2.4 * rows + 1.2), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, np.atleast_1d(fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0])


def table(rows: Iterable[Iterable[Any]], header: Iterable[str] | None = None,
          classes: Iterable[str] | None = None) -> str:
    """An HTML table of cells (escaped); ``classes``: one CSS class per row."""
    out = ["<table>"]
    if header is not None:
        out.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr>")
    klass = list(classes) if classes is not None else None
    for i, row in enumerate(rows):
        attr = f' class="{klass[i]}"' if klass else ""
        out.append(f"<tr{attr}>" + "".join(f"<td>{html.escape(_cell(v))}</td>" for v in row) + "</tr>")
    return "\n".join(out + ["</table>"])


def page(title: str, sections: list[tuple[str, str]]) -> str:
    """A whole HTML document of (heading, HTML body) sections."""
    body = "\n".join(f"<h2>{html.escape(h)}</h2>\n{b}" for h, b in sections)
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            f"<style>{STYLE}</style></head><body><h1>{html.escape(title)}</h1>\n{body}\n</body></html>\n")


def image(uri: str, alt: str) -> str:
    """An embedded figure."""
    return f'<img src="{uri}" alt="{html.escape(alt)}">'


def dive_report(log: EpisodeLog, extra: list[tuple[str, str]] | None = None) -> str:
    """The HTML report of one dive; ``extra`` sections (heading, HTML) go before the plots."""
    meta = {k: v for k, v in log.metadata.items() if k != "envelope"}
    results = log.results or {"outcome": "unknown (no results record: the writer was killed)"}
    events = [e for e in log.events if e.name != "episode.state"]
    sections = [
        ("Dive", table([(k, v) for k, v in meta.items()]) + ("<p>Recovered from a killed writer: "
                                                             f"{html.escape(str(log.recovery))}</p>" if log.recovered else "")),
        ("Results", table([(k, v) for k, v in results.items()])),
        (f"Events ({len(events)}, state changes left out)",
         table([(f"{e.t_s:.2f}", e.level.name.lower(), e.name, e.message) for e in events], ("t s", "level", "event", "message"),
               [e.level.name.lower() for e in events])),
        *(extra or []),
    ]
    plots = [(name, png(fig)) for name, fig in figures(log)]
    for name, make in (("envelope margins", _margins), ("loop timing and link health", _timing),
                       ("navigation residuals and rejected readings", _navigation)):
        fig, axes = make(log)
        plots.append((name, png(fig)))
    sections.append(("Plots", "\n".join(image(uri, name) for name, uri in plots)))
    envelope = log.metadata.get("envelope")
    if envelope is not None:
        sections.append(("Envelope", f"<pre>{html.escape(json.dumps(envelope, indent=1))}</pre>"))
    return page(f"Dive {log.path.name}", sections)


def _margins(log: EpisodeLog) -> tuple[Figure, Any]:
    """How far the dive stayed from the envelope's hard limits: depth, pitch, roll."""
    fig, axes = new_figure(3)
    env = log.metadata.get("envelope") or {}
    nav = log.telemetry_filtered
    t = np.asarray(nav.get("t_s", []), float)
    for ax, (label, key, limit_key, fn) in zip(axes, (
            ("depth margin, m", "z", "hard_max_depth_m", lambda v: v),
            ("pitch margin, deg", "theta", "max_pitch_rad", np.abs),
            ("roll margin, deg", "phi", "max_roll_rad", np.abs))):
        limit = env.get(limit_key)
        if t.size and key in nav and limit is not None:
            margin = float(limit) - fn(np.asarray(nav[key], float))
            ax.plot(t, np.degrees(margin) if "deg" in label else margin)
            ax.axhline(0.0, color="tab:red", linewidth=0.8)
        ax.set_ylabel(label)
        _mark_events(ax, log)
    axes[-1].set_xlabel("t, s")
    fig.suptitle("Envelope margins (hard limits; red: the limit; lines: interventions)")
    return fig, axes


def _timing(log: EpisodeLog) -> tuple[Figure, Any]:
    """Tick lateness and compute time; telemetry rate and drops."""
    fig, axes = new_figure(2)
    lt, lh = log.loop_timing, log.link_health
    if len(lt.get("t_s", [])):
        axes[0].plot(lt["t_s"], np.asarray(lt["jitter_s"], float) * 1e3, label="lateness")
        axes[0].plot(lt["t_s"], np.asarray(lt["compute_s"], float) * 1e3, label="compute")
        axes[0].legend(loc="upper right")
    axes[0].set_ylabel("ms")
    if len(lh.get("t_s", [])):
        axes[1].plot(lh["t_s"], lh.get("rx_rates_hz.telemetry", np.zeros(len(lh["t_s"]))), label="telemetry rate, Hz")
        axes[1].plot(lh["t_s"], lh.get("dropped", np.zeros(len(lh["t_s"]))), label="dropped (count)")
        axes[1].legend(loc="upper right")
    axes[-1].set_xlabel("t, s")
    fig.suptitle("Loop timing and link health")
    return fig, axes


def _navigation(log: EpisodeLog) -> tuple[Figure, Any]:
    """Raw minus filtered depth, pitch and heading; the readings the filter's gate refused."""
    from firmware_iface.angles import wrap_angle

    fig, axes = new_figure(3)
    raw, nav = log.telemetry_raw, log.telemetry_filtered
    rejected = [e for e in log.events if e.name.startswith("navigation.rejected")]
    for ax, (raw_key, key, label) in zip(axes, (("depth_m", "z", "depth, m"), ("pitch_rad", "theta", "pitch, rad"),
                                                ("yaw_rad", "psi", "heading, rad"))):
        if len(raw.get("t_s", [])) and len(nav.get("t_s", [])) and key in nav:
            idx = np.clip(np.searchsorted(nav["t_s"], raw["t_s"], side="right") - 1, 0, None)
            e = np.asarray(raw[raw_key], float) - np.asarray(nav[key], float)[idx]
            ax.plot(raw["t_s"], wrap_angle(e) if key != "z" else e, linewidth=0.7)
        for ev in rejected:
            ax.axvline(ev.t_s, color="tab:red", alpha=0.5, linewidth=0.8)
        ax.set_ylabel(label)
    axes[-1].set_xlabel("t, s")
    fig.suptitle(f"Navigation residuals, raw - filtered ({len(rejected)} readings rejected by the gate: red)")
    return fig, axes


def _mark_events(ax: Any, log: EpisodeLog) -> None:
    for ev in log.events:
        if ev.level.name in ("WARNING", "ERROR", "FATAL"):
            ax.axvline(ev.t_s, color="tab:orange", alpha=0.4, linewidth=0.8)


def _cell(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (dict, list, tuple)):
        return json.dumps(v, default=str)
    return str(v)


Section = tuple[str, str]
SectionMaker = Callable[[EpisodeLog], list[Section]]
