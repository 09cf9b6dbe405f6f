"""Transport variants: the bridge listening (udpin) for a vehicle that sends first; a CAN bus that
echoes every node's own frames back to it (as udp_multicast does)."""

from __future__ import annotations

import asyncio
import socket

import pytest

from firmware_iface import ActuatorCommand, open_link
from sim.plant import Plant
from sim.vehicle_mavlink import MavlinkVehicle
from tests.links.conftest import SpyFirmware, connected, run


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_bridge_listens_and_the_vehicle_sends_first() -> None:
    async def body() -> None:
        port = _free_udp_port()
        firmware = SpyFirmware(Plant())
        async with MavlinkVehicle(firmware, f"udpout:127.0.0.1:{port}", speed=2.0):
            async with open_link(f"mavlink:udpin:127.0.0.1:{port}") as link:
                await link.arm(timeout=3.0)
                await link.send_command(ActuatorCommand(800.0, 0.0, 0.0))
                await link.next_telemetry(2.0)
                await asyncio.sleep(0.1)
                assert [c.propeller_rpm for c in firmware.handled] == [pytest.approx(800.0)]

    run(body())


def test_can_bus_that_echoes_own_frames() -> None:
    async def body() -> None:
        echo = {"receive_own_messages": True}
        async with connected("can", vehicle_options=echo, link_options=echo) as h:
            await h.link.arm(timeout=3.0)
            for _ in range(3):
                await h.link.send_command(ActuatorCommand(700.0, 0.0, 0.0))
                await asyncio.sleep(0.02)
            await h.link.next_telemetry(2.0)
            assert len(h.firmware.handled) == 3  # type: ignore[attr-defined]
            assert h.link.health().dropped == 0  # our own frames are ignored, not counted as bad

    run(body())
