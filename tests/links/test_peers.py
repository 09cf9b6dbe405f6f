"""A listening vehicle answers only peers that proved themselves, a bounded set that ages out.

Absence of telemetry at a socket is judged against the operator's link: once the operator has
received further snapshots (the vehicle writes each burst to every peer in one pass), anything
meant for the other socket would already be in its receive buffer.
"""

from __future__ import annotations

import asyncio
import socket
import time

from pymavlink.dialects.v20 import common as mavlink2

from firmware_iface.transports import mavlink_profile as profile
from firmware_iface.transports.mavlink_io import signing_key
from firmware_iface.transports.mavlink_peers import MAX_PEERS
from tests.links.conftest import connected, run, until

KEY = "mullaya shared secret"


def _heartbeat(system: int, key: str | None = None) -> bytes:
    mav = mavlink2.MAVLink(None, system, 1)
    if key is not None:
        mav.signing.secret_key = signing_key(key)
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 7
        mav.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    return profile.bridge_heartbeat().pack(mav)


def _sock() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


def _received(sock: socket.socket) -> int:
    n = 0
    while True:
        try:
            sock.recv(65535)
        except BlockingIOError:
            return n
        n += 1


async def _operator_sees_more_telemetry(link, n: int = 3) -> None:  # type: ignore[no-untyped-def]
    for _ in range(n):
        await link.next_telemetry(2.0)


def test_one_byte_or_an_unsigned_message_earns_no_telemetry_from_a_signing_vehicle() -> None:
    async def body() -> None:
        async with connected("mavlink", vehicle_options={"signing_key": KEY}, link_options={"signing_key": KEY}) as h:
            vehicle = ("127.0.0.1", h.vehicle.local_port)  # type: ignore[union-attr]
            garbage, unsigned, wrong, signed = _sock(), _sock(), _sock(), _sock()
            try:
                garbage.sendto(b"\x00", vehicle)
                unsigned.sendto(_heartbeat(42), vehicle)
                wrong.sendto(_heartbeat(43, key="not the key"), vehicle)
                signed.sendto(_heartbeat(44, key=KEY), vehicle)
                await _operator_sees_more_telemetry(h.link)
                await until(lambda: _received(signed) > 0, 2.0)  # a key holder is answered
                assert (_received(garbage), _received(unsigned), _received(wrong)) == (0, 0, 0)
                peers = h.vehicle._endpoint.peers  # type: ignore[union-attr]
                assert signed.getsockname() in peers and len(peers) == 2  # the operator and the key holder
            finally:
                for sock in (garbage, unsigned, wrong, signed):
                    sock.close()

    run(body())


def test_without_signing_the_peer_set_is_bounded_and_ages_out() -> None:
    async def body() -> None:
        async with connected("mavlink") as h:
            vehicle = ("127.0.0.1", h.vehicle.local_port)  # type: ignore[union-attr]
            peers = h.vehicle._endpoint.peers  # type: ignore[union-attr]
            peers.timeout_s = 1.5  # the operator's link beats at 1 Hz and stays; the crowd falls silent
            garbage = _sock()
            crowd = [_sock() for _ in range(3 * MAX_PEERS)]
            try:
                garbage.sendto(b"\x00", vehicle)
                for i, sock in enumerate(crowd):
                    sock.sendto(_heartbeat(50 + i), vehicle)
                await _operator_sees_more_telemetry(h.link)
                assert len(peers) == MAX_PEERS and peers.refused >= 2 * MAX_PEERS
                assert _received(garbage) == 0
                answered = [sock for sock in crowd if _received(sock) > 0]
                assert 0 < len(answered) < MAX_PEERS  # the operator kept its place
                await until(lambda: len(peers) == 1, 5.0)  # the silent ones aged out
                await _operator_sees_more_telemetry(h.link)
                for sock in crowd:
                    _received(sock)
                await _operator_sees_more_telemetry(h.link)
                assert sum(_received(sock) for sock in crowd) == 0
                assert h.link.health().connected
            finally:
                for sock in (garbage, *crowd):
                    sock.close()

    run(body())
