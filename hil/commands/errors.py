"""Turn library errors into one clear line (``Error: ...``, exit status 1) at the CLI boundary."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import click

F = TypeVar("F", bound=Callable[..., Any])

# Errors that are the user's input or the environment's state, not bugs: reported in one line.
_USER_ERRORS: tuple[type[BaseException], ...] = (ValueError, OSError, TimeoutError, LookupError)


def one_line_errors(func: F) -> F:
    """Decorate a click command so that expected errors print ``Error: ...`` and exit with 1."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except click.ClickException:
            raise
        except _USER_ERRORS as exc:
            raise click.ClickException(f"{type(exc).__name__}: {exc}") from exc

    return wrapper  # type: ignore[return-value]


def project_error_types() -> tuple[type[BaseException], ...]:
    """The base error classes of the three packages (for commands that catch more than ValueError)."""
    from firmware_iface.errors import FirmwareIfaceError
    from sim.errors import SimError

    return (FirmwareIfaceError, SimError)
