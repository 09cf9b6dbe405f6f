"""The ``hil`` command (composition root: the one place in ``hil`` that may import ``sim``)."""

from __future__ import annotations

import click

from hil.commands.sim_run import sim_command


@click.group()
@click.version_option(package_name="mullaya-hil")
def main() -> None:
    """MULLAYA hardware-in-the-loop bridge."""


main.add_command(sim_command)
