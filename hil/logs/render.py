"""The ``hil review`` summary as rich tables."""

from __future__ import annotations

import json
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.table import Table

from hil.logs.reader import Event
from hil.logs.summary import EpisodeSummary, display_unit

MAX_EVENT_ROWS = 30


def render_summary(summary: EpisodeSummary, console: Console, *, title: str = "Episode") -> None:
    """Print the summary: the episode, tracking errors, results and the first events."""
    meta = summary.metadata
    main = Table(title=title, show_header=False, title_justify="left")
    main.add_column("item", style="bold")
    main.add_column("value")
    controller = meta.get("controller", meta.get("policy", "-"))
    for label, value in (
        ("scenario", meta.get("scenario", "-")),
        ("controller / policy", controller),
        ("seed", meta.get("seed", "-")),
        ("link", meta.get("link_url", "-")),
        ("software", meta.get("software_version", "-")),
        ("recovered", "yes (writer was killed; results missing)" if summary.recovered else "no"),
        ("duration", f"{summary.duration_s:.1f} s"),
        ("max depth", "-" if summary.max_depth_m is None else f"{summary.max_depth_m:.2f} m"),
        ("messages", f"{sum(summary.message_counts.values())} on {len(summary.message_counts)} topics"),
        ("events", _events_text(summary)),
        ("cost", "-" if summary.cost is None else f"{summary.cost:.4g}"),
        ("sum of stage cost", "-" if summary.stage_cost_sum is None else f"{summary.stage_cost_sum:.4g}"),
    ):
        main.add_row(label, escape(_text(value)))
    if summary.missing_metadata:
        main.add_row("missing metadata", escape(", ".join(summary.missing_metadata)), style="yellow")
    console.print(main)

    if summary.tracking or summary.result_errors:
        errors = Table(title="Tracking errors", title_justify="left")
        for col in ("state", "source", "RMS", "max |e|", "final"):
            errors.add_column(col, justify="right" if col in ("RMS", "max |e|", "final") else "left")
        for s in summary.tracking:
            scale, unit = display_unit(s.key)
            errors.add_row(s.key, s.source, f"{s.rms * scale:.3g} {unit}", f"{s.max_abs * scale:.3g} {unit}",
                           f"{s.final * scale:.3g} {unit}")
        for key, value in summary.result_errors.items():
            errors.add_row(key, "results", _text(value), "", "")
        console.print(errors)

    if summary.results:
        results = Table(title="Results", show_header=False, title_justify="left")
        results.add_column("key", style="bold")
        results.add_column("value")
        for key, value in summary.results.items():
            results.add_row(escape(key), escape(_text(value)))
        console.print(results)

    if summary.events:
        # Envelope interventions repeat every tick while they last: one row per kind of event.
        groups: dict[tuple[str, str], list[Event]] = {}
        for ev in summary.events:
            groups.setdefault((ev.level.name, ev.name), []).append(ev)
        events = Table(title="Events", title_justify="left")
        for col in ("level", "name", "count", "first (s)", "last (s)", "last message"):
            events.add_column(col, justify="right" if col in ("count", "first (s)", "last (s)") else "left",
                              overflow="fold")
        for (level, name), evs in list(groups.items())[:MAX_EVENT_ROWS]:
            events.add_row(level, name, str(len(evs)), f"{evs[0].t_s:.2f}", f"{evs[-1].t_s:.2f}",
                           escape(evs[-1].message))
        if len(groups) > MAX_EVENT_ROWS:
            events.caption = f"{len(groups) - MAX_EVENT_ROWS} more kinds of event not shown"
        console.print(events)


def _events_text(summary: EpisodeSummary) -> str:
    if not summary.events:
        return "none"
    counts = ", ".join(f"{n} {level.lower()}" for level, n in sorted(summary.events_by_level.items()))
    return f"{len(summary.events)} ({counts})"


def _text(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (dict, list)):
        return json.dumps(value, separators=(", ", ": "))
    return str(value)
