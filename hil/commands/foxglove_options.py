"""``--foxglove [HOST:]PORT`` and ``--origin LAT,LON`` of ``hil dive`` and ``hil campaign``."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any, TypeVar

import click

from hil.foxglove.address import GeoOrigin, parse_origin, parse_server_address
from hil.foxglove.dive_scene import DiveScene
from hil.foxglove.scene import course_of

if TYPE_CHECKING:
    from hil.foxglove.live import LiveServer
    from hil.safety.config import EnvelopeConfig
    from hil.scenario import Scenario

F = TypeVar("F", bound=Callable[..., Any])


def foxglove_options(f: F) -> F:
    """Add the two options to a command (as ``foxglove`` and ``origin`` keyword arguments)."""
    f = click.option("--origin", "origin", default=None, metavar="LAT,LON",
                     help="Geodetic origin of the NED frame, deg, for the Map panel (the scenario's "
                          "[scenario] origin_lat_deg/origin_lon_deg by default; none: no /location).")(f)
    f = click.option("--foxglove", "foxglove", default=None, metavar="[HOST:]PORT",
                     help="Serve the dive live to Foxglove on a WebSocket server (host 127.0.0.1 unless "
                          "named; port 0 picks a free one).")(f)
    return f


def resolve_origin(text: str | None, scenario: Scenario | None) -> GeoOrigin | None:
    """``--origin`` if given, else the scenario's origin, else None.

    Raises:
        FoxgloveConfigError: ``--origin`` does not parse or is out of range.
    """
    if text is not None:
        return parse_origin(text)
    if scenario is not None and scenario.origin_deg is not None:
        return GeoOrigin(*scenario.origin_deg)
    return None


def make_scene(envelope: EnvelopeConfig, scenario: Scenario | None, origin: GeoOrigin | None,
               phase: str = "test", duration_s: float | None = None) -> DiveScene:
    """The Foxglove scene of one dive of ``scenario`` (None: the envelope only)."""
    course = course_of(scenario, phase, duration_s) if scenario is not None else None
    return DiveScene(envelope, course, origin)


@contextlib.contextmanager
def live_view(text: str | None) -> Iterator[LiveServer | None]:
    """The live server of ``--foxglove`` for the command's lifetime (None: not asked for); prints
    where it listens, and at the end how many messages it dropped.

    Raises:
        FoxgloveConfigError: the address does not parse.
        FoxgloveServerError: the server cannot bind.
    """
    if text is None:
        yield None
        return
    address = parse_server_address(text)
    from hil.foxglove.live import LiveServer

    server = LiveServer(address)
    note = "" if address.loopback else " (reachable from other machines)"
    click.echo(f"foxglove: serving {server.url}{note}", err=True)
    try:
        yield server
    finally:
        server.close()
        s = server.stats
        click.echo(f"foxglove: {s.published} messages sent, {s.dropped} dropped (viewer too slow), "
                   f"{s.errors} failed", err=True)
