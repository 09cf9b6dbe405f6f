"""One error family for the operator side, and the exit codes of the ``hil`` command.

Every error ``hil`` raises on purpose derives from :class:`HilError`; each package narrows it
(``ScenarioError``, ``EnvelopeConfigError``, ``LogError``...). The PILCO library keeps its own
family (``hil.pilco.errors.PilcoError``), as do ``firmware_iface`` and ``sim``. The CLI turns any
of these into one ``Error: ...`` line and the error's :attr:`HilError.exit_code`
(``hil.commands.errors``).
"""

from __future__ import annotations

import enum


class ExitCode(enum.IntEnum):
    """What a ``hil`` command's exit status means (documented in the README, "Exit codes")."""

    OK = 0
    """Done: a dive completed or ran its planned duration, a command did its work."""
    ERROR = 1
    """An expected error (bad input, unreadable file, lost link...): one ``Error:`` line."""
    USAGE = 2
    """A command line click could not parse (its own usage message)."""
    ABORTED = 3
    """The dive flew and was aborted (envelope limit, controller crash, lost link); it ended safe."""
    PREFLIGHT_FAILED = 4
    """The preflight refused the vehicle: nothing was armed."""
    DECLINED = 5
    """The operator answered no at a dive prompt; the campaign resumes from its run directory."""
    INTERRUPTED = 130
    """Ctrl-C (128 + SIGINT); a stop signal exits with 128 + its number."""


class HilError(Exception):
    """Base of every error the operator side raises on purpose (not a bug)."""

    exit_code: int = ExitCode.ERROR


class ConfigError(HilError, ValueError):
    """A value given by the user (option, file, setting) is malformed or out of range."""


class OperatorDeclined(HilError):
    """The operator answered no at a dive prompt; nothing was armed."""

    exit_code = ExitCode.DECLINED
