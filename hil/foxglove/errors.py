"""Errors of the Foxglove views."""

from __future__ import annotations

from hil.errors import ConfigError, HilError


class FoxgloveConfigError(ConfigError):
    """A ``--foxglove`` address or an ``--origin`` that does not parse or is out of range."""


class FoxgloveServerError(HilError):
    """The live server could not start (the port is taken, the address is not ours)."""
