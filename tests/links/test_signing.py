"""MAVLink 2 signing, enforced at both ends: right key accepted; wrong key or none rejected and counted."""

from __future__ import annotations

import asyncio
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_iface import ActuatorCommand, LinkTimeout
from firmware_iface.transports import mavlink_profile as profile
from sim.plant import Plant
from tests.links.conftest import SpyFirmware, connected, run

KEY = "mullaya shared secret"


def _unsigned_command_datagram(cmd: ActuatorCommand) -> bytes:
    mav = mavlink2.MAVLink(None, 42, 1)
    return profile.encode_command(cmd).pack(mav)


def test_right_key_is_accepted_and_forged_commands_are_not_applied() -> None:
    async def body() -> None:
        async with connected("mavlink", vehicle_options={"signing_key": KEY}, link_options={"signing_key": KEY}) as h:
            link = h.link
            await link.arm(timeout=3.0)
            await link.send_command(ActuatorCommand(1000.0, 0.0, 0.0))
            await asyncio.sleep(0.2)
            assert [c.propeller_rpm for c in h.firmware.handled] == [pytest.approx(1000.0)]
            assert link.health().dropped == 0
            # The bridge beats under its own system id, never the ground stations' 255.
            assert h.vehicle._peers == {(profile.BRIDGE_SYSTEM_ID, profile.BRIDGE_COMPONENT_ID)}  # type: ignore[union-attr]
            # An unsigned command from elsewhere, while armed: counted, never applied.
            rejected = h.firmware.rejected_commands
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                sock.sendto(_unsigned_command_datagram(ActuatorCommand(3000.0, 0.3, 0.3)),
                            ("127.0.0.1", h.vehicle.local_port))  # type: ignore[union-attr]
            await asyncio.sleep(0.3)
            assert len(h.firmware.handled) == 1
            assert h.firmware.rejected_commands == rejected + 1
            assert link.status is not None and link.status.rejected_commands >= rejected  # reported on the wire

    run(body())


def test_wrong_key_is_rejected_at_both_ends() -> None:
    async def body() -> None:
        firmware = SpyFirmware(Plant())
        with pytest.raises(LinkTimeout):
            async with connected("mavlink", firmware=firmware, vehicle_options={"signing_key": KEY},
                                 link_options={"signing_key": "not the key"}, connect_timeout=1.0):
                pass  # pragma: no cover - the bridge drops every wrongly signed vehicle heartbeat
        assert firmware.rejected_commands > 0, "the vehicle counts the bridge's wrongly signed messages"
        assert firmware.handled == [] and not firmware.armed

    run(body())


def test_no_key_cannot_arm_or_command_a_signing_vehicle() -> None:
    async def body() -> None:
        async with connected("mavlink", vehicle_options={"signing_key": KEY}) as h:
            # Without a key the bridge does not enforce, so it hears the vehicle; the vehicle does
            # enforce, so nothing the bridge sends is accepted.
            with pytest.raises(LinkTimeout):
                await h.link.arm(timeout=1.0)
            await h.link.send_command(ActuatorCommand(2000.0, 0.0, 0.0))
            await asyncio.sleep(0.2)
            assert not h.firmware.armed and h.firmware.handled == []
            assert h.firmware.rejected_commands >= 3  # heartbeat, COMMAND_LONG retries, the command

    run(body())


def test_a_signing_bridge_rejects_an_unsigned_vehicle() -> None:
    async def body() -> None:
        with pytest.raises(LinkTimeout):
            async with connected("mavlink", link_options={"signing_key": KEY}, connect_timeout=0.6):
                pass  # pragma: no cover

    run(body())


def test_replayed_or_reordered_commands_are_stale() -> None:
    async def body() -> None:
        firmware = SpyFirmware(Plant(), deadman=False)
        async with connected("mavlink", firmware=firmware) as h:
            await h.link.arm(timeout=3.0)
            mav = mavlink2.MAVLink(None, 200, 191)
            newer = profile.encode_command(ActuatorCommand(1000.0, 0.0, 0.0, time_s=10.0)).pack(mav)
            older = profile.encode_command(ActuatorCommand(2000.0, 0.0, 0.0, time_s=9.0)).pack(mav)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                for datagram in (newer, older, newer):
                    sock.sendto(datagram, ("127.0.0.1", h.vehicle.local_port))  # type: ignore[union-attr]
                    await asyncio.sleep(0.02)
            await asyncio.sleep(0.1)
            # The replay of `newer` carries the same stamp: not older, so applied again (idempotent).
            assert [c.propeller_rpm for c in firmware.handled] == [pytest.approx(1000.0)] * 2
            assert firmware.rejected_commands == 1

    run(body())
