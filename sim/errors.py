"""Errors of the SIL plant."""

from __future__ import annotations


class SimError(Exception):
    """Base of every error raised by :mod:`sim`."""


class ParamError(SimError, ValueError):
    """A parameter file or override is missing, malformed or physically inconsistent."""


class PlantInputError(SimError, ValueError):
    """A command, initial state or option given to the plant is non-finite or out of range."""


class FaultSpecError(SimError, ValueError):
    """A fault specification (from code or the command line) cannot be parsed."""


class PlantDiverged(SimError, ArithmeticError):
    """The integrated state became non-finite or left the model's validity (|pitch| near 90 deg)."""
