"""``--foxglove [HOST:]PORT`` and ``--origin LAT,LON`` of ``hil dive`` and ``hil campaign``."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any, TypeVar

import click

from hil.foxglove.address import GeoOrigin, ServerAddress, parse_origin, parse_server_address
from hil.foxglove.dive_scene import DiveScene
from hil.foxglove.scene import course_of

if TYPE_CHECKING:
    from hil.foxglove.live import LiveServer
    from hil.safety.config import EnvelopeConfig
    from hil.scenario import Scenario

F = TypeVar("F", bound=Callable[..., Any])


def _address(ctx: click.Context, param: click.Parameter, value: str | None) -> ServerAddress | None:
    # Parsed while the command line is read, so a bad value stops the command before anything starts.
    return None if value is None else parse_server_address(value)


def _origin(ctx: click.Context, param: click.Parameter, value: str | None) -> GeoOrigin | None:
    return None if value is None else parse_origin(value)


def foxglove_options(f: F) -> F:
    """Add the two options to a command: ``foxglove`` (a :class:`ServerAddress` or None) and
    ``origin`` (a :class:`GeoOrigin` or None) keyword arguments. A bad value raises
    :class:`FoxgloveConfigError` (one ``Error:`` line)."""
    f = click.option("--origin", "origin", default=None, metavar="LAT,LON", callback=_origin,
                     help="Geodetic origin of the NED frame, deg, for the Map panel (the scenario's "
                          "[scenario] origin_lat_deg/origin_lon_deg by default; none: no /location).")(f)
    f = click.option("--foxglove", "foxglove", default=None, metavar="[HOST:]PORT", callback=_address,
                     help="Serve the dive live to Foxglove on a WebSocket server (host 127.0.0.1 unless "
                          "named; port 0 picks a free one).")(f)
    return f


def resolve_origin(origin: GeoOrigin | None, scenario: Scenario | None) -> GeoOrigin | None:
    """``--origin`` if given, else the scenario's origin, else None."""
    if origin is not None:
        return origin
    if scenario is not None and scenario.origin_deg is not None:
        return GeoOrigin(*scenario.origin_deg)
    return None


def make_scene(envelope: EnvelopeConfig, scenario: Scenario | None, origin: GeoOrigin | None,
               phase: str = "test", duration_s: float | None = None) -> DiveScene:
    """The Foxglove scene of one dive of ``scenario`` (None: the envelope only)."""
    course = course_of(scenario, phase, duration_s) if scenario is not None else None
    return DiveScene(envelope, course, origin)


@contextlib.contextmanager
def live_view(address: ServerAddress | None) -> Iterator[LiveServer | None]:
    """The live server of ``--foxglove`` for the command's lifetime (None: not asked for); prints
    where it listens, and at the end how many messages it dropped.

    Raises:
        FoxgloveServerError: the server cannot bind.
    """
    if address is None:
        yield None
        return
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
