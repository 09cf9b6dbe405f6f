"""Link errors: heartbeat loss, bus errors and bus-off, refused commands, bad URLs, timeouts."""

from __future__ import annotations

import asyncio

import can
import pytest

from firmware_iface import (
    ActuatorCommand,
    CommandRefused,
    LinkConfigError,
    LinkError,
    LinkLost,
    LinkTimeout,
    open_link,
)
from firmware_iface.transports.can import CanLink
from firmware_iface.transports.mavlink import MavlinkLink
from sim.faults import FaultSchedule
from sim.plant import Plant
from tests.links.conftest import SpyFirmware, connected, run


@pytest.mark.parametrize("kind", ["mavlink", "can"])
def test_heartbeat_loss_declares_the_link_lost(kind: str) -> None:
    async def body() -> None:
        async with connected(kind) as h:
            h.link.heartbeat_timeout_s = 0.6  # the watchdog reads it at each check
            assert h.vehicle is not None
            await h.vehicle.stop()  # the vehicle falls silent
            with pytest.raises(LinkLost):
                async for _ in h.link.telemetry(timeout=3.0):
                    pass
            assert not h.link.health().connected
            with pytest.raises(LinkLost):
                await h.link.send_command(ActuatorCommand.neutral())
            with pytest.raises(LinkLost):
                await h.link.arm(timeout=1.0)

    run(body())


@pytest.mark.parametrize("kind", ["mavlink", "can", "sil"])
def test_refused_arm_raises_command_refused(kind: str) -> None:
    async def body() -> None:
        faults = FaultSchedule.parse(["stuck:rudder"])
        if kind == "sil":
            options = {"link_options": {"faults": faults}}
        else:
            options = {"firmware": SpyFirmware(Plant(faults=faults))}
        async with connected(kind, **options) as h:  # type: ignore[arg-type]
            with pytest.raises(CommandRefused):
                await h.link.arm(timeout=3.0)
            assert h.link.health().connected  # a refusal is an answer, not a failure

    run(body())


def test_can_error_frames_are_counted_and_bus_off_is_a_lost_link() -> None:
    async def body() -> None:
        async with connected("can") as h:
            channel = h.link.url.split(":", 2)[2]
            other = can.Bus(interface="virtual", channel=channel)
            try:
                dropped = h.link.health().dropped
                other.send(can.Message(arbitration_id=0x004, is_error_frame=True, data=bytes(8)))  # controller problem
                await asyncio.sleep(0.2)
                assert h.link.health().dropped == dropped + 1
                assert "error frame" in (h.link.health().last_error or "")
                await h.link.next_telemetry(2.0)  # still usable
                other.send(can.Message(arbitration_id=0x040, is_error_frame=True, data=bytes(8)))  # bus-off
                with pytest.raises(LinkLost, match="bus-off"):
                    async for _ in h.link.telemetry(timeout=2.0):
                        pass
                with pytest.raises(LinkLost):
                    await h.link.send_command(ActuatorCommand.neutral())
            finally:
                other.shutdown()

    run(body())


def test_can_send_failure_is_a_link_error() -> None:
    async def body() -> None:
        async with connected("can") as h:
            def refuse(*args: object, **kwargs: object) -> None:
                raise can.CanOperationError("Transmit buffer full")

            h.link._endpoint._bus.send = refuse  # type: ignore[attr-defined]
            with pytest.raises(LinkError, match="Transmit buffer full"):
                await h.link.send_command(ActuatorCommand.neutral())

    run(body())


def test_stale_can_commands_are_rejected() -> None:
    async def body() -> None:
        firmware = SpyFirmware(Plant(), deadman=False)
        async with connected("can", firmware=firmware) as h:
            await h.link.arm(timeout=3.0)
            codec = h.link._endpoint.codec  # type: ignore[attr-defined]
            channel = h.link.url.split(":", 2)[2]
            other = can.Bus(interface="virtual", channel=channel)
            try:
                frame = codec.command_frame(ActuatorCommand(1000.0, 0.0, 0.0), counter=4)
                other.send(frame)
                other.send(frame)  # a replay: same counter
                other.send(codec.command_frame(ActuatorCommand(1200.0, 0.0, 0.0), counter=12))  # a jump: out of order
                await asyncio.sleep(0.2)
            finally:
                other.shutdown()
            assert [c.propeller_rpm for c in firmware.handled] == [pytest.approx(1000.0)]
            assert firmware.rejected_commands == 2

    run(body())


def test_connect_times_out_without_a_vehicle() -> None:
    async def body() -> None:
        for url in ("mavlink:udpout:127.0.0.1:9", "can:virtual:nobody-here"):
            link = open_link(url)
            with pytest.raises(LinkTimeout):
                await link.connect(timeout=0.3)
            assert isinstance(LinkTimeout("x"), TimeoutError)

    run(body())


def test_urls_pick_the_transport() -> None:
    assert isinstance(open_link("mavlink:udpout:127.0.0.1:14550"), MavlinkLink)
    assert isinstance(open_link("can:virtual:vehicle"), CanLink)
    assert type(open_link("sil:")).__name__ == "SilLink"
    for bad in ("nonsense", "warp:drive", "can:virtual", "mavlink:"):
        with pytest.raises(LinkConfigError):
            open_link(bad)
    with pytest.raises(LinkConfigError, match="255"):
        open_link("mavlink:udpout:127.0.0.1:14550", source_system=255)
    with pytest.raises(LinkConfigError):
        open_link("mavlink:udpout:127.0.0.1:14550", signing_key=b"short")


def test_can_url_options_reach_the_bus() -> None:
    from firmware_iface.transports.can_io import parse_can_url

    assert parse_can_url("udp_multicast:239.74.163.2?receive_own_messages=false&ttl=0") == (
        "udp_multicast", "239.74.163.2", {"receive_own_messages": False, "ttl": 0})
