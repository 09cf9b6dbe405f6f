"""Errors raised by :mod:`hil.guidance`."""

from __future__ import annotations
from hil.errors import HilError


class GuidanceError(HilError, ValueError):
    """A guidance law was given an impossible geometry or configuration (e.g. no targets)."""
