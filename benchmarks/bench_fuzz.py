"""Fuzz both ends of each wire transport with generated inputs; count crashes and bad commands.

Run: ``python benchmarks/bench_fuzz.py [--inputs 100000] [--seed 0] [--transports mavlink,can]``

Per transport an armed SIL vehicle (deadman off, so it stays armed and applying) and a connected
bridge link run in one process. The inputs go to both: MAVLink datagrams to the vehicle's and to
the bridge's UDP port, CAN frames onto the shared ``virtual`` bus (each end filters its own ids).
Inputs are, in equal shares: random bytes; MAVLink magic or a known CAN id followed by noise;
well-formed messages (correct CRC) of the types each end understands, with random field values
(NaN, infinities, huge, out of range, wrong group or target, valid); and valid messages with bits
flipped or the tail cut. A vehicle that is disarmed by a generated disarm request is re-armed.

With ``--flood N`` it first measures the CPU of a ``hil sil`` vehicle process with a bridge
connected, then with N more addresses that each sent it one byte (``--transports none`` to skip
the fuzzing).

Printed per transport: inputs sent and received (all datagrams or frames the two ends read,
the legitimate traffic included), crashes (a handler that raised, or an exception
that reached the event loop: must be 0), commands applied and how many of them were outside the
wire's range (must be 0), and whether the vehicle still answers a legitimate command, telemetry
request and arm/disarm round trip afterwards.
"""

from __future__ import annotations

import argparse
import asyncio
import math
import os
import random
import re
import socket
import struct
import subprocess
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import can
from pymavlink.dialects.v20 import common as mavlink2

from firmware_iface import ActuatorCommand, Link, open_link
from firmware_iface.errors import LinkError
from firmware_iface.limits import MAX_FIN_ANGLE_RAD, MAX_PROPELLER_RPM
from firmware_iface.transports import mavlink_profile as profile
from firmware_iface.transports.can_codec import BRIDGE_FRAMES, VEHICLE_FRAMES, CanCodec, profile2_crc
from sim.firmware import Firmware
from sim.plant import Plant

_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 1e38, -1e38, 3.4e38, 1e-45)


class _CountingFirmware(Firmware):
    """Counts every applied command and those outside the wire's range."""

    def __init__(self) -> None:
        super().__init__(Plant())
        self.deadman_s = math.inf  # stays armed and applying through the whole run
        self.applied = 0
        self.out_of_range = 0

    def handle_command(self, command: ActuatorCommand) -> bool:
        applied = super().handle_command(command)
        if applied:
            self.applied += 1
            values = (command.propeller_rpm, command.rudder_rad, command.elevator_rad)
            if not (all(math.isfinite(v) for v in values) and 0.0 <= command.propeller_rpm <= MAX_PROPELLER_RPM
                    and abs(command.rudder_rad) <= MAX_FIN_ANGLE_RAD and abs(command.elevator_rad) <= MAX_FIN_ANGLE_RAD):
                self.out_of_range += 1
        return applied


@dataclass
class Result:
    """What one transport's run found."""

    transport: str
    sent: int = 0
    received: int = 0
    crashes: int = 0
    applied: int = 0
    out_of_range: int = 0
    rearms: int = 0
    answering: bool = False
    seconds: float = 0.0
    crash_reasons: list[str] = field(default_factory=list)


def _float(rng: random.Random) -> float:
    kind = rng.random()
    if kind < 0.3:
        return rng.choice(_FLOATS)
    if kind < 0.6:
        return rng.uniform(-2.0, 2.0)
    return rng.uniform(-1e6, 1e6)


def _int(rng: random.Random, bits: int) -> int:
    return rng.choice((0, 1, (1 << bits) - 1, rng.getrandbits(bits)))


# ----- MAVLink ------------------------------------------------------------------------------------
def _mav_to_vehicle(rng: random.Random, mav: mavlink2.MAVLink) -> mavlink2.MAVLink_message:
    kind = rng.randrange(4)
    if kind == 0:
        # Mostly values near the valid range, so that many commands are applied and checked.
        controls = [0.0] * 8
        for i in (1, 2, 3):  # elevator, rudder, propeller
            controls[i] = rng.uniform(-1.1, 1.1) if rng.random() < 0.8 else _float(rng)
        if rng.random() < 0.2:
            controls[rng.randrange(8)] = _float(rng)
        return mavlink2.MAVLink_set_actuator_control_target_message(
            rng.choice((0, 0, _int(rng, 64))), rng.choice((0, 0, 0, 1)), rng.choice((0, 1, 1, 2)),
            rng.choice((0, 1)), controls)
    if kind == 1:
        command = rng.choice((mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, _int(rng, 16)))
        return mavlink2.MAVLink_command_long_message(rng.choice((0, 1, 2)), rng.choice((0, 1)), command,
                                                     _int(rng, 8), *(_float(rng) for _ in range(7)))
    if kind == 2:
        return mavlink2.MAVLink_heartbeat_message(_int(rng, 8), _int(rng, 8), _int(rng, 8), _int(rng, 32),
                                                  _int(rng, 8), 3)
    return mavlink2.MAVLink_timesync_message(rng.choice((0, _int(rng, 63))), _int(rng, 63))


def _mav_to_bridge(rng: random.Random, mav: mavlink2.MAVLink) -> mavlink2.MAVLink_message:
    kind = rng.randrange(8)
    t = rng.choice((0, _int(rng, 63), 10**6 * rng.randrange(1000)))
    if kind == 0:
        return mavlink2.MAVLink_actuator_output_status_message(t, _int(rng, 32), [_float(rng) for _ in range(32)])
    if kind == 1:
        return mavlink2.MAVLink_attitude_message(t // 1000 % 2**32, *(_float(rng) for _ in range(6)))
    if kind == 2:
        return mavlink2.MAVLink_scaled_pressure_message(t // 1000 % 2**32, _float(rng), _float(rng),
                                                        rng.randrange(-32768, 32768))
    if kind == 3:
        return mavlink2.MAVLink_local_position_ned_message(t // 1000 % 2**32, *(_float(rng) for _ in range(6)))
    if kind == 4:
        return mavlink2.MAVLink_named_value_int_message(t // 1000 % 2**32, rng.choice((b"MLY_TEL", b"OTHER")),
                                                        rng.randrange(-2**31, 2**31))
    if kind == 5:
        return mavlink2.MAVLink_heartbeat_message(rng.choice((mavlink2.MAV_TYPE_SUBMARINE, _int(rng, 8))),
                                                  _int(rng, 8), _int(rng, 8), _int(rng, 32), _int(rng, 8), 3)
    if kind == 6:
        return mavlink2.MAVLink_command_ack_message(rng.choice((mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, _int(rng, 16))),
                                                    _int(rng, 8), 0, 0, 0, 0)
    return mavlink2.MAVLink_statustext_message(_int(rng, 8), bytes(rng.getrandbits(8) for _ in range(50)))


def mavlink_input(rng: random.Random, to_vehicle: bool) -> bytes:
    """One generated datagram for the vehicle (``to_vehicle``) or for the bridge."""
    kind = rng.randrange(4)
    if kind == 0:
        return rng.randbytes(rng.randrange(0, 300))
    if kind == 1:
        return rng.choice((b"\xfd", b"\xfe")) + rng.randbytes(rng.randrange(0, 280))
    system = profile.BRIDGE_SYSTEM_ID if to_vehicle else profile.VEHICLE_SYSTEM_ID
    mav = mavlink2.MAVLink(None, rng.choice((system, system, _int(rng, 8))), rng.choice((1, 191, _int(rng, 8))))
    mav.seq = rng.randrange(256)
    msg = (_mav_to_vehicle if to_vehicle else _mav_to_bridge)(rng, mav)
    try:
        data = bytearray(msg.pack(mav))
    except (struct.error, ValueError, TypeError, OverflowError):
        return rng.randbytes(40)  # a field value the packer refuses: send noise instead
    if kind == 3:  # damage a well-formed packet
        if rng.random() < 0.5:
            for _ in range(rng.randrange(1, 9)):
                i = rng.randrange(len(data) * 8)
                data[i // 8] ^= 1 << (i % 8)
        else:
            data = data[: rng.randrange(len(data))]
    return bytes(data)


# ----- CAN ----------------------------------------------------------------------------------------
def can_input(rng: random.Random, codec: CanCodec, ids: list[int]) -> can.Message:
    """One generated frame: noise, a known id with a random payload and a valid CRC, or a flipped frame."""
    kind = rng.randrange(5)
    if kind == 0:
        return can.Message(arbitration_id=rng.randrange(0x800), data=rng.randbytes(rng.randrange(9)),
                           is_extended_id=False)
    if kind == 4:  # a well-formed command near the valid range, any counter
        try:
            return codec.command_frame(ActuatorCommand(rng.uniform(0, 3000), rng.uniform(-0.6, 0.6),
                                                       rng.uniform(-0.6, 0.6)), rng.randrange(16))
        except LinkError:
            kind = 1  # beyond the DBC's range: cannot be encoded, send a random well-formed frame
        except ValueError:
            kind = 1
    arb = rng.choice(ids)
    data = bytearray(rng.randbytes(8))
    if kind in (1, 2):  # a well-formed frame (right length and CRC) with random signal values
        data[0] = profile2_crc(bytes(data), arb & 0xFF)
    if kind == 3:  # a valid command with bits flipped
        frame = codec.command_frame(ActuatorCommand(rng.uniform(0, 3000), rng.uniform(-0.5, 0.5),
                                                    rng.uniform(-0.5, 0.5)), rng.randrange(16))
        data = bytearray(frame.data)
        for _ in range(rng.randrange(1, 4)):
            i = rng.randrange(64)
            data[i // 8] ^= 1 << (i % 8)
        arb = frame.arbitration_id
    return can.Message(arbitration_id=arb, data=bytes(data[: 8 if kind != 2 else rng.randrange(9)]),
                       is_extended_id=rng.random() < 0.02)


# ----- the runs -----------------------------------------------------------------------------------
async def _answers(link: Link, firmware: _CountingFirmware) -> bool:
    """A legitimate command stream is applied again, telemetry flows, and arm/disarm round trips work."""
    try:
        if not firmware.armed:
            await link.arm(3.0)
        before = firmware.applied
        await link.next_telemetry(3.0)
        deadline = time.monotonic() + 3.0
        while firmware.applied == before and time.monotonic() < deadline:
            # A command stream at 20 Hz, as a bridge sends it (a forged CAN counter costs a few).
            await link.send_command(ActuatorCommand(700.0, 0.01, -0.01))
            await asyncio.sleep(0.05)
        await link.disarm(3.0)
        await link.arm(3.0)
        return firmware.applied > before and link.health().connected
    except LinkError:
        return False


def _instrument(result: Result, on_bad: Any) -> Any:
    def counting(reason: str) -> None:
        if reason.startswith("handler failed"):
            result.crashes += 1
            result.crash_reasons.append(reason)
        on_bad(reason)
    return counting


async def _drive(result: Result, link: Link, firmware: _CountingFirmware, send: Any, n: int) -> None:
    loop = asyncio.get_running_loop()

    def on_loop_error(_loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
        result.crashes += 1
        result.crash_reasons.append(str(context.get("exception") or context.get("message")))

    loop.set_exception_handler(on_loop_error)
    started = time.perf_counter()
    for i in range(n):
        send(i)
        result.sent += 1
        if i % 32 == 31:
            await asyncio.sleep(0.0005)  # let the readers drain: the kernel would drop the rest
        if i % 50 == 49 and not firmware.armed:
            try:
                await link.arm(3.0)
                result.rearms += 1
            except LinkError:
                pass  # a generated ACK or disarm got in the way: try again at the next check
    await asyncio.sleep(0.2)
    result.seconds = time.perf_counter() - started
    result.answering = await _answers(link, firmware)
    result.applied, result.out_of_range = firmware.applied, firmware.out_of_range
    loop.set_exception_handler(None)


async def fuzz_mavlink(n: int, seed: int) -> Result:
    """``n`` generated datagrams to each of the vehicle and the bridge."""
    from sim.vehicle_mavlink import MavlinkVehicle

    result, rng, firmware = Result("mavlink"), random.Random(seed), _CountingFirmware()
    async with MavlinkVehicle(firmware, "udpin:127.0.0.1:0") as vehicle:
        async with open_link(f"mavlink:udpout:127.0.0.1:{vehicle.local_port}") as link:
            await link.arm(3.0)
            for endpoint in (vehicle._endpoint, link._endpoint):  # type: ignore[attr-defined]
                endpoint._on_bad = _instrument(result, endpoint._on_bad)
                receive = endpoint._receive

                def counted(conn: Any, receive: Any = receive) -> Any:
                    data, address = receive(conn)
                    result.received += bool(data)
                    return data, address
                endpoint._receive = counted
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
            targets = (("127.0.0.1", vehicle.local_port), ("127.0.0.1", link.local_port))  # type: ignore[attr-defined]

            def send(i: int) -> None:
                to_vehicle = i % 2 == 0
                sock.sendto(mavlink_input(rng, to_vehicle), targets[0 if to_vehicle else 1])
            try:
                await _drive(result, link, firmware, send, 2 * n)
            finally:
                sock.close()
    return result


async def fuzz_can(n: int, seed: int) -> Result:
    """``n`` generated frames on the bus both ends share."""
    from sim.vehicle_can import CanVehicle

    result, rng, firmware, codec = Result("can"), random.Random(seed), _CountingFirmware(), CanCodec()
    channel = f"fuzz-{seed}-{time.monotonic_ns()}"
    ids = [codec.frame_id(name) for name in sorted(BRIDGE_FRAMES | VEHICLE_FRAMES)]
    async with CanVehicle(firmware, f"virtual:{channel}") as vehicle:
        async with open_link(f"can:virtual:{channel}") as link:
            await link.arm(3.0)
            for endpoint in (vehicle._endpoint, link._endpoint):  # type: ignore[attr-defined]
                endpoint._on_bad = _instrument(result, endpoint._on_bad)
                on_frame = endpoint._on_frame

                def counted(frame: can.Message, on_frame: Any = on_frame) -> None:
                    result.received += 1
                    on_frame(frame)
                endpoint._on_frame = counted
            attacker = can.Bus(interface="virtual", channel=channel)
            try:
                await _drive(result, link, firmware, lambda i: attacker.send(can_input(rng, codec, ids)), n)
            finally:
                attacker.shutdown()
    result.received //= 2  # both ends see every frame on the bus
    return result


# ----- a crowd of one-byte senders ----------------------------------------------------------------
def _cpu_s(pid: int) -> float:
    fields = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def _vehicle_cpu_percent(pid: int, seconds: float) -> float:
    c0, t0 = _cpu_s(pid), time.monotonic()
    await asyncio.sleep(seconds)
    return 100.0 * (_cpu_s(pid) - c0) / (time.monotonic() - t0)


async def flood(senders: int, seconds: float) -> tuple[float, float, bool]:
    """Vehicle CPU (%) of ``hil sil`` with one bridge connected, then with ``senders`` more
    addresses that each sent it one byte; and whether the bridge still got telemetry."""
    proc = subprocess.Popen([sys.executable, "-c", "from hil.commands.sil import sil_command; sil_command()",
                             "--mavlink", "udpin:127.0.0.1:0"], stderr=subprocess.PIPE, text=True)
    socks: list[socket.socket] = []
    try:
        assert proc.stderr is not None
        port = int(re.search(r"\(port (\d+)\)", proc.stderr.readline()).group(1))  # type: ignore[union-attr]
        async with open_link(f"mavlink:udpout:127.0.0.1:{port}") as link:
            await link.next_telemetry(5.0)
            idle = await _vehicle_cpu_percent(proc.pid, seconds)
            for _ in range(senders):
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
                sock.sendto(b"\x00", ("127.0.0.1", port))
                socks.append(sock)
            await asyncio.sleep(0.5)
            flooded = await _vehicle_cpu_percent(proc.pid, seconds)
            await link.next_telemetry(5.0)
            return idle, flooded, link.health().connected
    finally:
        for sock in socks:
            sock.close()
        proc.terminate()
        proc.wait(10)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--inputs", type=int, default=100_000, help="generated inputs per transport and direction")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--transports", default="mavlink,can", help="comma-separated, or 'none'")
    parser.add_argument("--flood", type=int, default=0, metavar="N",
                        help="also measure a `hil sil` vehicle's CPU with N one-byte senders")
    parser.add_argument("--flood-seconds", type=float, default=5.0)
    args = parser.parse_args()
    if args.flood:
        idle, flooded, connected = asyncio.run(flood(args.flood, args.flood_seconds))
        print(f"# hil sil vehicle CPU, one bridge connected: {idle:.1f} %; with {args.flood} one-byte senders "
              f"more: {flooded:.1f} % (over {args.flood_seconds:g} s each); bridge still connected: {connected}")
    if args.transports == "none":
        return
    print(f"# bench_fuzz: {args.inputs} inputs per transport and direction, seed {args.seed}")
    print(f"{'transport':<10}{'sent':>9}{'received':>10}{'crashes':>9}{'applied':>9}{'out of range':>14}"
          f"{'re-arms':>9}{'answering':>11}{'seconds':>9}")
    for name in args.transports.split(","):
        run = {"mavlink": fuzz_mavlink, "can": fuzz_can}[name]
        r = asyncio.run(run(args.inputs, args.seed))
        print(f"{r.transport:<10}{r.sent:>9}{r.received:>10}{r.crashes:>9}{r.applied:>9}{r.out_of_range:>14}"
              f"{r.rearms:>9}{'yes' if r.answering else 'NO':>11}{r.seconds:>9.1f}")
        for reason in r.crash_reasons[:5]:
            print(f"  crash: {reason}")


if __name__ == "__main__":
    main()
