"""``hil review LOG.mcap``: summary table, review plots and an optional CSV of the telemetry."""

from __future__ import annotations

import json
import pathlib
from typing import Any

import click
from rich.console import Console

from hil.commands.tables import WIDE, console_is_terminal
from hil.logs import read_episode
from hil.logs.summary import EpisodeSummary, summarize


def default_out_dir(log_path: pathlib.Path) -> pathlib.Path:
    """``runs/dive.mcap`` -> ``runs/dive_review/``."""
    return log_path.with_name(f"{log_path.stem}_review")


@click.command("review")
@click.argument("log_path", metavar="LOG.mcap", type=click.Path(exists=True, dir_okay=False, path_type=pathlib.Path))
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=pathlib.Path), default=None,
              help="Folder for the PNG plots [default: LOG_review/ next to the log].")
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False, path_type=pathlib.Path), default=None,
              help="Also export the telemetry (raw, with the filtered state held) to this CSV file.")
@click.option("--no-plots", is_flag=True, help="Print the summary only.")
@click.option("--foxglove-layout", "layout_path", type=click.Path(dir_okay=False, path_type=pathlib.Path), default=None,
              help="Also write the Foxglove layout for this log (its panels with data) to this JSON file.")
@click.option("--report", "report_path", type=click.Path(dir_okay=False, path_type=pathlib.Path), default=None,
              help="Also write a self-contained HTML report of the dive (plots embedded) to this file.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object instead of tables.")
def review_command(log_path: pathlib.Path, out_dir: pathlib.Path | None, csv_path: pathlib.Path | None,
                   no_plots: bool, layout_path: pathlib.Path | None = None, report_path: pathlib.Path | None = None,
                   as_json: bool = False) -> None:
    """Summarise an episode log and plot it (path, depth, attitude, commands, errors).

    A log whose writer was killed is recovered in memory (the file is left as it is).
    """
    console = Console(stderr=as_json, width=None if console_is_terminal() else WIDE)
    log = read_episode(log_path)
    if log.recovered and log.recovery is not None:
        console.print(f"[yellow]recovered:[/] {log.recovery}")
    summary = summarize(log)
    if as_json:
        click.echo(json.dumps(summary_dict(summary), default=_jsonable))
    else:
        from hil.logs.render import render_summary

        render_summary(summary, console, title=f"Episode {log_path.name}")
    if not no_plots:
        from hil.logs.plots import write_plots

        target = out_dir if out_dir is not None else default_out_dir(log_path)
        paths = write_plots(log, target)
        console.print(f"plots: {len(paths)} PNG files in {target}")
    if csv_path is not None:
        from hil.logs.export import write_csv

        header = write_csv(log, csv_path)
        console.print(f"csv: {len(log.telemetry_raw['t_s'])} rows x {len(header)} columns -> {csv_path}")
    if report_path is not None:
        from hil.commands.report import dive_html

        report_path.write_text(dive_html(log_path), encoding="utf-8")
        console.print(f"report: {report_path}")
    if layout_path is not None:
        from hil.foxglove.layout import topics_with_messages, write_layout

        console.print(f"foxglove layout: {write_layout(layout_path, topics_with_messages(log_path))}")


def summary_dict(summary: EpisodeSummary) -> dict[str, Any]:
    """``hil review --json``: the summary's figures (tracking errors as RMS, max and final)."""
    return {
        "duration_s": summary.duration_s, "max_depth_m": summary.max_depth_m, "recovered": summary.recovered,
        "metadata": summary.metadata, "results": summary.results, "message_counts": summary.message_counts,
        "events_by_level": summary.events_by_level, "cost": summary.cost, "stage_cost_sum": summary.stage_cost_sum,
        "events": [{"t_s": e.t_s, "level": e.level.name.lower(), "name": e.name, "message": e.message}
                   for e in summary.events],
        "tracking": {f"{s.key} ({s.source})": {"rms": s.rms, "max_abs": s.max_abs, "final": s.final}
                     for s in summary.tracking},
        "missing_metadata": list(summary.missing_metadata),
    }


def _jsonable(value: Any) -> Any:
    return value.tolist() if hasattr(value, "tolist") else str(value)
