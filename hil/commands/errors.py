"""The CLI's one error handler: every expected error becomes one ``Error: ...`` line and its exit code.

Expected errors are the operator side's family (:class:`hil.errors.HilError`), the other packages'
families (``firmware_iface``, ``sim``, the PILCO library) and the operating system's (a file that
cannot be read or written). Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

from typing import Any

import click

from firmware_iface.errors import FirmwareIfaceError
from hil.errors import ExitCode, HilError
from hil.pilco.errors import PilcoError
from sim.errors import SimError

EXPECTED_ERRORS: tuple[type[BaseException], ...] = (HilError, FirmwareIfaceError, SimError, PilcoError, OSError)


class CommandFailed(HilError, click.ClickException):
    """An expected error, as click prints it (``Error: <type>: <message>``) with the error's exit code."""

    def __init__(self, exc: BaseException) -> None:
        super().__init__(f"{type(exc).__name__}: {exc}")
        self.exit_code = int(getattr(exc, "exit_code", ExitCode.ERROR))


class ErrorHandlingGroup(click.Group):
    """A click group whose subcommands' expected errors end in one line (:class:`CommandFailed`)."""

    def invoke(self, ctx: click.Context) -> Any:
        """Run the subcommand; an expected error becomes :class:`CommandFailed`."""
        try:
            return super().invoke(ctx)
        except click.ClickException:
            raise
        except EXPECTED_ERRORS as exc:
            raise CommandFailed(exc) from exc
