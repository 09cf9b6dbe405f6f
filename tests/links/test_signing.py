"""MAVLink 2 signing, enforced at both ends: right key accepted; wrong key or none rejected and counted."""

from __future__ import annotations

import asyncio
import hashlib
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware_iface import ActuatorCommand, LinkTimeout
from firmware_iface.transports import mavlink_profile as profile
from sim.plant import Plant
from tests.links.conftest import SpyFirmware, connected, run, until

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
            await until(lambda: h.firmware.handled, 2.0)
            assert [c.propeller_rpm for c in h.firmware.handled] == [pytest.approx(1000.0)]
            assert link.health().dropped == 0
            # The bridge beats under its own system id, never the ground stations' 255.
            assert h.vehicle._peers == {(profile.BRIDGE_SYSTEM_ID, profile.BRIDGE_COMPONENT_ID)}  # type: ignore[union-attr]
            # An unsigned command from elsewhere, while armed: counted, never applied.
            rejected = h.firmware.rejected_commands
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                sock.sendto(_unsigned_command_datagram(ActuatorCommand(3000.0, 0.3, 0.3)),
                            ("127.0.0.1", h.vehicle.local_port))  # type: ignore[union-attr]
            await until(lambda: h.firmware.rejected_commands > rejected, 2.0)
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


def test_no_key_cannot_connect_to_arm_or_command_a_signing_vehicle() -> None:
    async def body() -> None:
        firmware = SpyFirmware(Plant())
        # The vehicle enforces signing: it drops the bridge's unsigned packets and, since the
        # bridge never proved itself with a signed one, never answers it.
        with pytest.raises(LinkTimeout, match="signing"):
            async with connected("mavlink", firmware=firmware, vehicle_options={"signing_key": KEY},
                                 connect_timeout=1.0):
                pass  # pragma: no cover
        assert not firmware.armed and firmware.handled == []
        assert firmware.rejected_commands >= 1  # the bridge's heartbeats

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
                for k, datagram in enumerate((newer, older, newer), start=1):
                    sock.sendto(datagram, ("127.0.0.1", h.vehicle.local_port))  # type: ignore[union-attr]
                    # one at a time: each is judged against the one before
                    await until(lambda k=k: len(firmware.handled) + firmware.rejected_commands >= k, 2.0)
            # The replay of `newer` carries the same stamp: not older, so applied again (idempotent).
            assert [c.propeller_rpm for c in firmware.handled] == [pytest.approx(1000.0)] * 2
            assert firmware.rejected_commands == 1

    run(body())


def _forged_heartbeat(system: int, component: int, link_id: int, ahead_s: float) -> bytes:
    """A HEARTBEAT with someone's ids, signed with the wrong key and stamped ``ahead_s`` in the future."""
    mav = mavlink2.MAVLink(None, system, component)
    mav.signing.secret_key = hashlib.sha256(b"not the key").digest()
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = int((time.time() - 1420070400 + ahead_s) * 1e5)  # 10 us since 2015
    return mav.heartbeat_encode(mavlink2.MAV_TYPE_SUBMARINE, mavlink2.MAV_AUTOPILOT_GENERIC, 0, 0, 0).pack(mav)


def test_one_forged_packet_with_a_future_timestamp_locks_nobody_out() -> None:
    async def body() -> None:
        firmware = SpyFirmware(Plant(), deadman=False)
        async with connected("mavlink", firmware=firmware, vehicle_options={"signing_key": KEY},
                             link_options={"signing_key": KEY}) as h:
            link, vehicle = h.link, h.vehicle
            assert vehicle is not None
            await link.arm(timeout=3.0)
            rejected = firmware.rejected_commands
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
                # To the vehicle as the bridge (its link id is 1), to the bridge as the vehicle (0).
                sock.sendto(_forged_heartbeat(profile.BRIDGE_SYSTEM_ID, profile.BRIDGE_COMPONENT_ID, 1, 2.8 * 3600),
                            ("127.0.0.1", vehicle.local_port))  # type: ignore[attr-defined]
                sock.sendto(_forged_heartbeat(profile.VEHICLE_SYSTEM_ID, profile.VEHICLE_COMPONENT_ID, 0, 2.8 * 3600),
                            ("127.0.0.1", link.local_port))  # type: ignore[attr-defined]
            await until(lambda: firmware.rejected_commands > rejected and link.health().dropped > 0, 2.0)
            # The operator's signed traffic still gets through, both ways, after the forgery.
            await link.send_command(ActuatorCommand(1200.0, 0.0, 0.0))
            await until(lambda: [c.propeller_rpm for c in firmware.handled] == [pytest.approx(1200.0)], 2.0)
            beats: list[float] = []
            deliver = link._deliver_heartbeat
            link._deliver_heartbeat = lambda: (beats.append(time.monotonic()), deliver())[1]  # type: ignore[method-assign]
            await link.disarm(timeout=3.0)
            await link.arm(timeout=3.0)
            await until(lambda: len(beats) >= 2, 4.0)  # the vehicle's signed heartbeats still count
            assert firmware.armed and link.health().connected

    run(body())
