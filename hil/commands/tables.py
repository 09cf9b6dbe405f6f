"""Tables the CLI prints: full width off a terminal, so a log or a CI run keeps every cell whole."""

from __future__ import annotations

import sys

WIDE = 250
"""Columns of a console that is not a terminal (a file, a pipe, a CI log): no cell is cut."""


def console_is_terminal() -> bool:
    """True when standard output is a terminal (then rich fits tables to its width)."""
    return sys.stdout.isatty()
