"""Errors raised by :mod:`hil.control`."""

from __future__ import annotations
from hil.errors import HilError


class ControlError(HilError):
    """Base of every error raised by :mod:`hil.control`."""


class ControllerConfigError(ControlError, ValueError):
    """A controller was built with missing, unknown or inconsistent gains or settings."""


class ControlTimeError(ControlError, ValueError):
    """A controller was stepped with a non-finite or non-increasing time, or a non-positive dt."""
