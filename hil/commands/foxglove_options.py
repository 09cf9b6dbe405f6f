"""``--foxglove [HOST:]PORT`` and ``--origin LAT,LON`` of ``hil dive`` and ``hil campaign``.

The options are parsed while the command line is read (a bad value stops the command before
anything starts) into a :class:`FoxgloveView` kept in the click context, not passed as arguments:
a command reads it with :func:`foxglove_view`. The live server lives as long as the command's
context (``click.Context.with_resource``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import click

from hil.foxglove.address import GeoOrigin, ServerAddress, parse_origin, parse_server_address
from hil.foxglove.dive_scene import DiveScene
from hil.foxglove.scene import course_of

if TYPE_CHECKING:
    from hil.foxglove.live import LiveServer
    from hil.logs.sink import MessageSink
    from hil.safety.config import EnvelopeConfig
    from hil.scenario import Scenario

F = TypeVar("F", bound=Callable[..., Any])
_META = "hil.foxglove"


@dataclass
class FoxgloveView:
    """What a command was asked to show in Foxglove.

    Attributes:
        address: where to serve the live view (None: no live view).
        origin: ``--origin`` (None: the scenario's, if it has one).
        sink: the live server once started (:meth:`start`), or any message sink.
    """

    address: ServerAddress | None = None
    origin: GeoOrigin | None = None
    sink: MessageSink | None = None

    def origin_for(self, scenario: Scenario | None) -> GeoOrigin | None:
        """``--origin`` if given, else the scenario's origin, else None."""
        if self.origin is not None:
            return self.origin
        if scenario is not None and scenario.origin_deg is not None:
            return GeoOrigin(*scenario.origin_deg)
        return None

    def start(self) -> MessageSink | None:
        """Start the live server (once) for the rest of the command; None without ``--foxglove``.

        Raises:
            FoxgloveServerError: the server cannot bind.
        """
        if self.sink is None and self.address is not None:
            self.sink = click.get_current_context().with_resource(live_view(self.address))
        return self.sink

    def attach(self, flyer: Any) -> None:
        """Let a campaign's flyer give each dive its scene and the live server (started now)."""
        self.start()
        flyer.foxglove = self

    def scene(self, envelope: EnvelopeConfig, scenario: Scenario | None, phase: str = "test",
              duration_s: float | None = None) -> DiveScene:
        """The Foxglove scene of one dive of ``scenario`` (None: the envelope only)."""
        course = course_of(scenario, phase, duration_s) if scenario is not None else None
        return DiveScene(envelope, course, self.origin_for(scenario))


def foxglove_view() -> FoxgloveView:
    """The command's :class:`FoxgloveView` (an empty one outside a command or without the options)."""
    ctx = click.get_current_context(silent=True)
    view = ctx.meta.get(_META) if ctx is not None else None
    return view if view is not None else FoxgloveView()


def flyer_dive_options(flyer: Any, metadata: dict[str, Any], duration_s: float) -> dict[str, Any]:
    """``run_dive``'s ``scene`` and ``sink`` for one campaign dive (its phase's course)."""
    view: FoxgloveView = getattr(flyer, "foxglove", None) or FoxgloveView()
    return {"scene": view.scene(flyer.envelope, flyer.scenario, metadata.get("phase", "test"), duration_s),
            "sink": view.sink}


def _store(ctx: click.Context, param: click.Parameter, value: str | None) -> None:
    view = ctx.meta.setdefault(_META, FoxgloveView())
    if value is not None and param.name == "foxglove":
        view.address = parse_server_address(value)
    elif value is not None:
        view.origin = parse_origin(value)


def foxglove_options(f: F) -> F:
    """Add ``--foxglove`` and ``--origin`` to a command; a bad value raises
    :class:`hil.foxglove.errors.FoxgloveConfigError` (one ``Error:`` line)."""
    f = click.option("--origin", "origin", default=None, metavar="LAT,LON", callback=_store, expose_value=False,
                     help="Geodetic origin of the NED frame, deg, for the Map panel (the scenario's "
                          "[scenario] origin_lat_deg/origin_lon_deg by default; none: no /location).")(f)
    f = click.option("--foxglove", "foxglove", default=None, metavar="[HOST:]PORT", callback=_store,
                     expose_value=False,
                     help="Serve the dive live to Foxglove on a WebSocket server (host 127.0.0.1 unless "
                          "named; port 0 picks a free one).")(f)
    return f


@contextlib.contextmanager
def live_view(address: ServerAddress) -> Iterator[LiveServer]:
    """A live server on ``address``; prints where it listens, and at the end what it sent and dropped.

    Raises:
        FoxgloveServerError: the server cannot bind.
    """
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
