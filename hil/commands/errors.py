"""The CLI's one error handler: every expected error becomes one ``Error: ...`` line and its exit code.

Expected errors are the operator side's family (:class:`hil.errors.HilError`), the other packages'
families (``firmware_iface``, ``sim``, the PILCO library) and the operating system's (a file that
cannot be read or written). Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import click

from firmware_iface.errors import FirmwareIfaceError
from hil.errors import ExitCode, HilError
from hil.pilco.errors import PilcoError
from sim.errors import SimError

T = TypeVar("T")

EXPECTED_ERRORS: tuple[type[BaseException], ...] = (HilError, FirmwareIfaceError, SimError, PilcoError, OSError)


class CommandFailed(HilError, click.ClickException):
    """An expected error, as click prints it (``Error: <type>: <message>``) with the error's exit code."""

    def __init__(self, exc: BaseException) -> None:
        super().__init__(f"{type(exc).__name__}: {exc}")
        self.exit_code = int(getattr(exc, "exit_code", ExitCode.ERROR))


class Interrupted(HilError):
    """Ctrl-C ended the command (a dive commanded its safe state, disarmed and closed its log first)."""

    exit_code = ExitCode.INTERRUPTED


def run_with_one_line_errors(run: Callable[[], T]) -> T:
    """``run()``; an expected error becomes :class:`CommandFailed` (click prints its one line), and
    Ctrl-C exits with :attr:`ExitCode.INTERRUPTED` instead of click's 1."""
    try:
        return run()
    except click.ClickException:
        raise
    except KeyboardInterrupt as exc:
        raise CommandFailed(Interrupted("interrupted by Ctrl-C")) from exc
    except EXPECTED_ERRORS as exc:
        raise CommandFailed(exc) from exc
