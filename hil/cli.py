"""The ``hil`` command (composition root: the one place in ``hil`` that may import ``sim``).

Subcommands are imported only when run (or asked for their own ``--help``); ``hil --help`` lists
them from :data:`COMMANDS` without importing any, so it answers at once.
"""

from __future__ import annotations

import importlib
import os
import sys
from typing import Any

import click

COMMANDS: dict[str, tuple[str, str, str]] = {
    "sim": ("hil.commands.sim_run", "sim_command",
            "Run the SIL plant open loop with constant commands, starting level and..."),
    "sil": ("hil.commands.sil", "sil_command", "Run the SIL plant as a vehicle on MAVLink or CAN."),
    "dive": ("hil.commands.dive", "dive_command", "Run one dive (episode) and log it."),
    "preflight": ("hil.commands.preflight", "preflight_command",
                  "Check link, sensors, depth, attitude, actuators and deadman; exit 4 if any..."),
    "report": ("hil.commands.report", "report_command",
               "Write a self-contained HTML report of a campaign (RUN_DIR) or a dive (LOG.mcap)."),
    "review": ("hil.commands.review", "review_command",
               "Summarise an episode log and plot it (path, depth, attitude, commands, errors)."),
    "recover": ("hil.commands.recover", "recover_command",
                "Keep everything up to the last complete chunk of LOG.mcap and write it with a..."),
    "campaign": ("hil.commands.campaign", "campaign_command",
                 "Learn SCENARIO's controller with PILCO: explore, then train and dive, side by..."),
    "sweep": ("hil.commands.sweep", "sweep_command",
              "Run SCENARIO... x seeds x the grid's values as learning campaigns on Ray,..."),
    "train": ("hil.commands.campaign", "train_command",
              "Train the next policy of the campaign in RUN_DIR from its dive logs, and report."),
}
"""Subcommand -> (module, attribute, the one-line summary ``hil --help`` shows; a test holds it to the
command's own short help)."""


class LazyGroup(click.Group):
    """A click group whose subcommands live in modules imported on first use; their expected errors
    end in one ``Error:`` line (``hil.commands.errors``)."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        """Every subcommand name, sorted."""
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        """Import and return one subcommand (None for an unknown name)."""
        if cmd_name not in COMMANDS:
            return None
        module, attr, _ = COMMANDS[cmd_name]
        return getattr(importlib.import_module(module), attr)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The subcommands and their summaries, without importing them."""
        with formatter.section("Commands"):
            formatter.write_dl([(name, COMMANDS[name][2]) for name in self.list_commands(ctx)])

    def invoke(self, ctx: click.Context) -> Any:
        """Run the subcommand; an expected error becomes one ``Error:`` line and its exit code."""
        from hil.commands.errors import run_with_one_line_errors

        return run_with_one_line_errors(lambda: super(LazyGroup, self).invoke(ctx))


@click.group(cls=LazyGroup)
@click.version_option(package_name="mullaya-hil")
def main() -> None:
    """MULLAYA hardware-in-the-loop bridge."""


def entry(module: str | None = None) -> None:
    """The ``hil`` console script: ``main`` in a process that runs on jemalloc where the system
    has it (``hil.pilco._malloc.preload_env``), by executing itself again with it preloaded.

    An allocator can only be chosen when a process starts; the re-execution is the same command
    line in the same process id, so signals, exit codes and the terminal are the operator's own.
    ``module``: started as ``python -m MODULE`` (as the benchmarks start their sweeps), executed
    again the same way.
    """
    from hil.pilco._malloc import preload_env  # imports nothing heavy

    extra = preload_env()
    if module is not None:
        argv = [sys.executable, "-m", module, *sys.argv[1:]]
    elif sys.argv and os.path.exists(sys.argv[0]):
        argv = [sys.executable, *sys.argv]
    else:
        argv = []
    if extra and argv:
        try:
            os.execve(sys.executable, argv, {**os.environ, **extra})
        except OSError:  # cannot execute again: go on with the allocator this process has
            pass
    main()


if __name__ == "__main__":
    entry("hil.cli")
