"""The ``hil`` group: its listing imports no subcommand, and says what each one says of itself."""

from __future__ import annotations

import subprocess
import sys

import click

from hil.cli import COMMANDS, main


def test_the_listing_is_each_commands_own_short_help() -> None:
    ctx = click.Context(main)
    for name, (_, _, summary) in COMMANDS.items():
        command = main.get_command(ctx, name)
        assert command is not None and command.get_short_help_str(limit=80) == summary, name


def test_hil_help_imports_no_subcommand_and_no_numerics() -> None:
    probe = ("import sys\nfrom hil.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
             "print(sorted(m for m in sys.modules if m.split('.')[0] in ('numpy', 'jax', 'scipy', 'matplotlib')"
             " or m.startswith('hil.commands')))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    listing, imported = out.rsplit("\n", 2)[0], out.strip().splitlines()[-1]
    assert imported == "[]", imported
    for name in COMMANDS:
        assert name in listing
