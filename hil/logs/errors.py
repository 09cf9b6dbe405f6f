"""The error family of the episode log layer."""

from __future__ import annotations
from hil.errors import HilError


class LogError(HilError):
    """Base of every error raised by :mod:`hil.logs`."""


class LogValueError(LogError, ValueError):
    """A value handed to the writer cannot be logged (negative or non-finite time, bad level)."""


class LogClosed(LogError):
    """The writer was used after ``close()``."""


class LogCorrupt(LogError):
    """The file is not an MCAP file, or a record inside it is damaged (bad magic, CRC, length)."""


class LogTruncated(LogCorrupt):
    """The file ends before its summary and footer (a writer that was killed) and recovery is off,
    or it is cut so early that nothing can be recovered."""


class LogFormatError(LogError):
    """A valid MCAP file that is not a MULLAYA episode log (no episode metadata, unknown layout)."""
