"""The ``hil`` command (composition root: the one place in ``hil`` that may import ``sim``).

Subcommands are imported only when run (or listed by ``--help``), so a quick command such as
``hil sil`` does not pay for scipy, JAX or matplotlib at start-up.
"""

from __future__ import annotations

import importlib

import click

from hil.commands.errors import ErrorHandlingGroup

COMMANDS: dict[str, tuple[str, str]] = {
    "sim": ("hil.commands.sim_run", "sim_command"),
    "sil": ("hil.commands.sil", "sil_command"),
    "dive": ("hil.commands.dive", "dive_command"),
    "review": ("hil.commands.review", "review_command"),
    "recover": ("hil.commands.recover", "recover_command"),
    "campaign": ("hil.commands.campaign", "campaign_command"),
    "train": ("hil.commands.campaign", "train_command"),
}


class LazyGroup(ErrorHandlingGroup):
    """A click group whose subcommands live in modules imported on first use; their expected errors
    end in one ``Error:`` line (``hil.commands.errors``)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        """Every subcommand name, sorted."""
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        """Import and return one subcommand (None for an unknown name)."""
        if cmd_name not in COMMANDS:
            return None
        module, attr = COMMANDS[cmd_name]
        return getattr(importlib.import_module(module), attr)


@click.group(cls=LazyGroup)
@click.version_option(package_name="mullaya-hil")
def main() -> None:
    """MULLAYA hardware-in-the-loop bridge."""


if __name__ == "__main__":
    main()
