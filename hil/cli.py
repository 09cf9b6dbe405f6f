"""The ``hil`` command (composition root: the one place in ``hil`` that may import ``sim``)."""

from __future__ import annotations

import click


@click.group()
def main() -> None:
    """MULLAYA hardware-in-the-loop bridge."""
