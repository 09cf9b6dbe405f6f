"""One error family for the PILCO library (imports nothing, so the numpy control loop can use it)."""

from __future__ import annotations


class PilcoError(Exception):
    """Base of every error raised by :mod:`hil.pilco`."""


class ConfigError(PilcoError, ValueError):
    """A configuration value or argument has the wrong shape, sign or type."""


class DatasetError(PilcoError, ValueError):
    """Transitions handed to a :class:`~hil.pilco.dataset.Dataset` are malformed (shapes, NaN)."""


class NumericalError(PilcoError, ArithmeticError):
    """A numerical computation failed; raised instead of letting a NaN through."""


class NotPositiveDefiniteError(NumericalError):
    """A matrix that must be symmetric positive definite is not, even after the allowed jitter."""


class NonFiniteError(NumericalError):
    """A computed quantity (cost, gradient, moment) is NaN or infinite."""


class PolicyFileError(PilcoError):
    """Base of the errors of reading a policy file."""


class PolicyFileFormatError(PolicyFileError, ValueError):
    """The policy file is not valid JSON, lacks a key, or holds an array of the wrong shape."""


class PolicyFileVersionError(PolicyFileError):
    """The policy file has a format name or version this reader does not support."""


class PolicyFileHashError(PolicyFileError):
    """The policy file's content does not match its recorded SHA-256 (corrupted or edited)."""
