"""``hil recover LOG.mcap [-o OUT]``: rewrite a killed dive's log as a valid, indexed file."""

from __future__ import annotations

import pathlib

import click

from hil.logs import recover
from hil.logs.errors import LogCorrupt
from hil.logs.recover import default_output


@click.command("recover")
@click.argument("log_path", metavar="LOG.mcap", type=click.Path(exists=True, dir_okay=False, path_type=pathlib.Path))
@click.option("-o", "--output", "out_path", type=click.Path(dir_okay=False, path_type=pathlib.Path), default=None,
              help="Where to write [default: LOG.recovered.mcap next to the log]. May be LOG itself.")
def recover_command(log_path: pathlib.Path, out_path: pathlib.Path | None) -> None:
    """Keep everything up to the last complete chunk of LOG.mcap and write it with a summary and index."""
    target = out_path if out_path is not None else default_output(log_path)
    report = recover(log_path, target)
    click.echo(str(report))
    click.echo(f"written: {report.output}")
    if report.messages_kept == 0:
        raise LogCorrupt(f"{log_path}: no message could be recovered (every chunk is damaged)")
