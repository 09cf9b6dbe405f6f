"""``hil preflight --link URL``: the checklist before arming (``hil.episode.preflight``), one line per check."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable
from typing import Any

import click

from firmware_iface.link import Link
from firmware_iface.registry import split_url
from hil.commands.compose import make_link
from hil.episode.preflight import PreflightReport, require, run_preflight

PREFLIGHT_MODES = ("auto", "always", "skip")
"""``--preflight`` of a dive or a campaign: the checklist on a vehicle link only (auto), on every link,
or not at all (recorded in the dive's log)."""


def print_report(report: PreflightReport) -> None:
    """One ``PASS``/``FAIL`` line per check, with its figure."""
    for check in report.checks:
        click.echo(f"{'PASS' if check.passed else 'FAIL'}  {check.name:<18} {check.detail}")


async def checked_before_arming(link: Link, mode: str, metadata: dict[str, Any],
                                show: Callable[[PreflightReport], None] | None) -> None:
    """Run the preflight checklist unless ``mode`` says not to (``auto``: on a vehicle link only), and
    record what was done in the dive's ``metadata["preflight"]``.

    Raises:
        PreflightError: a check failed (nothing is armed for the dive).
    """
    if mode == "skip" or (mode == "auto" and split_url(link.url)[0] == "sil"):
        metadata["preflight"] = {"skipped": True, "why": "--preflight skip" if mode == "skip" else "sil: (auto)"}
        return
    report = await run_preflight(link)
    metadata["preflight"] = report.as_dict()
    if show is not None:
        show(report)
    require(report)


async def _run(url: str, faults: tuple[str, ...]) -> PreflightReport:
    link = make_link(url, faults=faults)
    try:
        return await run_preflight(link)
    finally:
        await link.close()


@click.command("preflight")
@click.option("--link", "url", default="sil:", show_default=True, help="sil: (embedded plant) or a vehicle URL.")
@click.option("--fault", "faults", multiple=True, metavar="SPEC", help="SIL fault, e.g. stuck:rudder=0@0 (repeatable).")
@click.option("--json", "as_json", is_flag=True, help="Print the report as one JSON object instead.")
def preflight_command(url: str, faults: tuple[str, ...], as_json: bool) -> None:
    """Check link, sensors, depth, attitude, actuators and deadman; exit 4 if any check fails."""
    report = asyncio.run(_run(url, faults))
    if as_json:
        click.echo(json.dumps(report.as_dict()))
    else:
        print_report(report)
    require(report)
