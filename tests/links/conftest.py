"""Shared harness for the link tests: a real vehicle server on loopback (or the in-process plant)
and the bridge link connected to it, the same for every transport (python-can's back2back shape).

No pytest-asyncio here: each test runs its own ``asyncio.run`` through :func:`run`, bounded.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import math
import time
from collections.abc import AsyncIterator, Coroutine
from dataclasses import dataclass
from typing import Any

import pytest

from firmware_iface import Link, open_link
from firmware_iface.vehicle import VehicleLoop
from sim.firmware import Firmware
from sim.plant import Plant

TRANSPORTS = ("mavlink", "can", "sil")
VEHICLE_SPEED = 2.0
"""Wire vehicles run at twice real time: the plant shows a response within a short test."""

_channels = itertools.count()


async def until(predicate: Any, timeout: float) -> None:
    """Wait until ``predicate()``, at most ``timeout`` s (polling: the vehicle runs on the same loop)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.01)


def run(coro: Coroutine[Any, Any, Any], timeout: float = 20.0) -> Any:
    """Run ``coro`` on a fresh event loop, failing after ``timeout`` s."""

    async def bounded() -> Any:
        return await asyncio.wait_for(coro, timeout)

    return asyncio.run(bounded())


@pytest.fixture(autouse=True)
def _no_signing_key_in_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    """A key in the developer's environment would make every MAVLink link of the tests sign."""
    monkeypatch.delenv("MULLAYA_SIGNING_KEY", raising=False)
    monkeypatch.delenv("MULLAYA_SIGNING_KEY_FILE", raising=False)


class SpyFirmware(Firmware):
    """A Firmware that records every command it was asked to apply.

    ``deadman=False`` switches the deadman off (a test that must stay armed and applying without
    a steady command stream); no configuration of the real firmware can do that.
    """

    def __init__(self, plant: Plant, *, deadman: bool = True, **kwargs: Any) -> None:
        super().__init__(plant, **kwargs)
        if not deadman:
            self.deadman_s = math.inf
        self.handled: list[Any] = []

    def handle_command(self, command: Any) -> bool:
        self.handled.append(command)
        return super().handle_command(command)


@dataclass
class Harness:
    """A connected link and, for wire transports, the vehicle server behind it."""

    kind: str
    link: Link
    firmware: Firmware
    vehicle: VehicleLoop | None


def make_vehicle(kind: str, firmware: Firmware, *, speed: float = VEHICLE_SPEED,
                 **options: Any) -> tuple[VehicleLoop, str]:
    """A (not yet started) vehicle server and a hint for its link URL (see :func:`link_url`)."""
    if kind == "mavlink":
        from sim.vehicle_mavlink import MavlinkVehicle

        return MavlinkVehicle(firmware, "udpin:127.0.0.1:0", speed=speed, **options), "mavlink"
    if kind == "can":
        from sim.vehicle_can import CanVehicle

        channel = f"links-test-{next(_channels)}"
        return CanVehicle(firmware, f"virtual:{channel}", speed=speed, **options), f"can:virtual:{channel}"
    raise ValueError(kind)


def link_url(kind: str, vehicle: VehicleLoop, url_hint: str) -> str:
    """The bridge URL for a started vehicle server."""
    if kind == "mavlink":
        return f"mavlink:udpout:127.0.0.1:{vehicle.local_port}"  # type: ignore[attr-defined]
    return url_hint


@contextlib.asynccontextmanager
async def connected(kind: str, *, firmware: Firmware | None = None, vehicle_options: dict[str, Any] | None = None,
                    link_options: dict[str, Any] | None = None, connect_timeout: float = 5.0) -> AsyncIterator[Harness]:
    """A vehicle (real plant unless ``firmware`` is given) and a connected link to it."""
    if kind == "sil":
        link = open_link("sil:", **(link_options or {}))
        await link.connect(connect_timeout)
        try:
            yield Harness(kind, link, link.firmware, None)  # type: ignore[attr-defined]
        finally:
            await link.close()
        return
    firmware = firmware if firmware is not None else SpyFirmware(Plant())
    vehicle, hint = make_vehicle(kind, firmware, **(vehicle_options or {}))
    await vehicle.start()
    try:
        link = open_link(link_url(kind, vehicle, hint), **(link_options or {}))
        await link.connect(connect_timeout)
        try:
            yield Harness(kind, link, firmware, vehicle)
        finally:
            await link.close()
    finally:
        await vehicle.stop()


@pytest.fixture(params=TRANSPORTS)
def transport(request: pytest.FixtureRequest) -> str:
    """Each transport in turn: the same test body runs over MAVLink, CAN and sil:."""
    return request.param
