"""``hil review LOG.mcap``: summary table, review plots and an optional CSV of the telemetry."""

from __future__ import annotations

import pathlib

import click
from rich.console import Console

from hil.logs import read_episode
from hil.logs.export import write_csv
from hil.logs.plots import write_plots
from hil.logs.render import render_summary
from hil.logs.summary import summarize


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
def review_command(log_path: pathlib.Path, out_dir: pathlib.Path | None, csv_path: pathlib.Path | None,
                   no_plots: bool, layout_path: pathlib.Path | None = None) -> None:
    """Summarise an episode log and plot it (path, depth, attitude, commands, errors).

    A log whose writer was killed is recovered in memory (the file is left as it is).
    """
    console = Console()
    log = read_episode(log_path)
    if log.recovered and log.recovery is not None:
        console.print(f"[yellow]recovered:[/] {log.recovery}")
    render_summary(summarize(log), console, title=f"Episode {log_path.name}")
    if not no_plots:
        target = out_dir if out_dir is not None else default_out_dir(log_path)
        paths = write_plots(log, target)
        console.print(f"plots: {len(paths)} PNG files in {target}")
    if csv_path is not None:
        header = write_csv(log, csv_path)
        console.print(f"csv: {len(log.telemetry_raw['t_s'])} rows x {len(header)} columns -> {csv_path}")
    if layout_path is not None:
        from hil.foxglove.layout import topics_with_messages, write_layout

        console.print(f"foxglove layout: {write_layout(layout_path, topics_with_messages(log_path))}")
