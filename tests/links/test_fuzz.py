"""Garbage datagrams and frames never crash a link or a vehicle and never reach the actuators.

The vehicle is armed throughout, so a garbage command that got through would be applied: the
spy firmware's ``handled`` list must stay as the legitimate traffic left it. Hypothesis runs
derandomised so the suite is reproducible.
"""

from __future__ import annotations

import asyncio
import socket
from typing import Any

import can
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from firmware_iface import ActuatorCommand
from firmware_iface.transports import mavlink_profile as profile
from firmware_iface.transports.can_codec import CanCodec
from sim.plant import Plant
from tests.links.conftest import Harness, SpyFirmware, connected

FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _valid_command_datagram() -> bytes:
    return profile.encode_command(ActuatorCommand(3000.0, 0.3, -0.3)).pack(mavlink2.MAVLink(None, 200, 191))


@st.composite
def corrupted(draw: st.DrawFn, valid: bytes) -> bytes:
    """``valid`` with 1..8 distinct bits flipped."""
    data = bytearray(valid)
    for i in draw(st.lists(st.integers(0, len(data) * 8 - 1), min_size=1, max_size=8, unique=True)):
        data[i // 8] ^= 1 << (i % 8)
    return bytes(data)


_MAV_GARBAGE = st.one_of(
    st.binary(min_size=0, max_size=300),
    st.binary(min_size=1, max_size=280).map(lambda b: b"\xfd" + b),  # MAVLink 2 magic, then noise
    st.binary(min_size=1, max_size=262).map(lambda b: b"\xfe" + b),  # MAVLink 1 magic, then noise
    corrupted(_valid_command_datagram()),
)


class _Session:
    """One armed vehicle and link on a private event loop, reused across hypothesis examples."""

    def __init__(self, kind: str) -> None:
        self.loop = asyncio.new_event_loop()
        self.firmware = SpyFirmware(Plant(), deadman=False)  # no deadman: stays armed and applying
        self._cm = connected(kind, firmware=self.firmware)
        self.h: Harness = self.loop.run_until_complete(asyncio.wait_for(self._cm.__aenter__(), 5.0))
        self.loop.run_until_complete(asyncio.wait_for(self.h.link.arm(), 3.0))

    def run(self, coro: Any, timeout: float = 5.0) -> Any:
        return self.loop.run_until_complete(asyncio.wait_for(coro, timeout))

    def close(self) -> None:
        self.run(self._cm.__aexit__(None, None, None))
        self.loop.close()


def _assert_dropped_and_still_working(session, vehicle, link) -> None:  # type: ignore[no-untyped-def]
    """After an attack: nothing reached the actuators, both ends counted drops, and both still work."""
    session.run(asyncio.sleep(0.1))
    assert session.firmware.handled == []
    assert vehicle.dropped > 0 and link.health().dropped > 0
    session.run(link.send_command(ActuatorCommand(500.0, 0.0, 0.0)))
    session.run(link.next_telemetry(2.0))
    session.run(asyncio.sleep(0.1))
    assert [c.propeller_rpm for c in session.firmware.handled] == [pytest.approx(500.0)]
    assert link.health().connected


def test_mavlink_garbage_datagrams() -> None:
    session = _Session("mavlink")
    link, vehicle = session.h.link, session.h.vehicle
    assert vehicle is not None
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    targets = [("127.0.0.1", vehicle.local_port), ("127.0.0.1", link.local_port)]  # type: ignore[attr-defined]
    try:
        @FUZZ
        @given(st.lists(_MAV_GARBAGE, min_size=1, max_size=8))
        def attack(datagrams: list[bytes]) -> None:
            for data in datagrams:
                for target in targets:
                    sock.sendto(data, target)
            session.run(asyncio.sleep(0.002))
            assert session.firmware.handled == []

        attack()
        _assert_dropped_and_still_working(session, vehicle, link)
    finally:
        sock.close()
        session.close()


_CODEC = CanCodec()
_VALID_CMD = _CODEC.command_frame(ActuatorCommand(3000.0, 0.3, -0.3), counter=1)
_IDS = [m.frame_id for m in _CODEC.db.messages]


@st.composite
def _can_frame(draw: st.DrawFn) -> can.Message:
    kind = draw(st.integers(0, 2))
    if kind == 0:  # random payload under one of our ids (or a stranger's)
        arb = draw(st.one_of(st.sampled_from(_IDS), st.integers(0, 0x7FF)))
        return can.Message(arbitration_id=arb, data=draw(st.binary(max_size=8)), is_extended_id=False)
    if kind == 1:  # a valid command with 1..3 bits flipped: CRC-8/AUTOSAR detects every such error
        data = bytearray(_VALID_CMD.data)
        for i in draw(st.lists(st.integers(0, 63), min_size=1, max_size=3, unique=True)):
            data[i // 8] ^= 1 << (i % 8)
        return can.Message(arbitration_id=_VALID_CMD.arbitration_id, data=data, is_extended_id=False)
    # extended ids, remote frames and FD frames are not ours
    return can.Message(arbitration_id=draw(st.sampled_from(_IDS)), data=draw(st.binary(max_size=8)),
                       is_extended_id=True)


def test_can_garbage_frames() -> None:
    session = _Session("can")
    link, vehicle = session.h.link, session.h.vehicle
    assert vehicle is not None
    channel = link.url.split(":", 2)[2]
    attacker = can.Bus(interface="virtual", channel=channel)
    try:
        @FUZZ
        @given(st.lists(_can_frame(), min_size=1, max_size=10))
        def attack(frames: list[can.Message]) -> None:
            for frame in frames:
                attacker.send(frame)
            session.run(asyncio.sleep(0.002))
            assert session.firmware.handled == []

        attack()
        _assert_dropped_and_still_working(session, vehicle, link)
    finally:
        attacker.shutdown()
        session.close()


def _bench_fuzz():  # type: ignore[no-untyped-def]
    import importlib.util
    import sys
    from pathlib import Path

    if "bench_fuzz" in sys.modules:
        return sys.modules["bench_fuzz"]
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_fuzz.py"
    spec = importlib.util.spec_from_file_location("bench_fuzz", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["bench_fuzz"] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("transport", ["mavlink", "can"])
def test_generated_inputs_both_ways_crash_nothing_and_apply_nothing_out_of_range(transport: str) -> None:
    """A small run of ``benchmarks/bench_fuzz.py`` (its figures for 1e5 inputs are in docs/safety.md)."""
    bench = _bench_fuzz()
    run = {"mavlink": bench.fuzz_mavlink, "can": bench.fuzz_can}[transport]
    result = asyncio.run(run(2000, 1))
    assert result.crashes == 0, result.crash_reasons[:5]
    assert result.out_of_range == 0
    assert result.applied > 0, "some generated commands were valid: the applied path was exercised"
    assert result.answering
