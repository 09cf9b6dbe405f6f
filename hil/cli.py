"""The ``hil`` command (composition root: the one place in ``hil`` that may import ``sim``)."""

from __future__ import annotations

import click

from hil.commands.campaign import campaign_command, train_command
from hil.commands.dive import dive_command
from hil.commands.recover import recover_command
from hil.commands.review import review_command
from hil.commands.sim_run import sim_command
from hil.commands.sil import sil_command


@click.group()
@click.version_option(package_name="mullaya-hil")
def main() -> None:
    """MULLAYA hardware-in-the-loop bridge."""


main.add_command(sim_command)
main.add_command(dive_command)
main.add_command(review_command)
main.add_command(recover_command)
main.add_command(campaign_command)
main.add_command(train_command)
main.add_command(sil_command)


if __name__ == "__main__":
    main()
