"""Benchmark the vehicle links on loopback: command-to-telemetry round trip and idle CPU.

Run: ``python benchmarks/bench_links.py [--samples 1000] [--idle-s 5]``. Prints one table.

Round trip: ``send_command`` until the next telemetry snapshot is delivered by the link. The
vehicle servers run with ``reply_on_command`` (a snapshot right after each accepted command), so
this is the transport's own latency, not the 20 Hz telemetry period. Rows:

* ``mavlink (2 procs)``: ``hil sil --mavlink udpin:127.0.0.1:PORT`` in its own process, UDP loopback.
* ``mavlink (1 proc)``: vehicle server and link on one event loop, UDP loopback.
* ``can virtual (1 proc)``: vehicle server and link on python-can's in-process ``virtual`` bus
  (no file descriptor: each side has a reader thread, so each hop is a thread wake-up).
* ``can udp_multicast (netns)``: the same over ``udp_multicast`` on loopback, inside a network
  namespace this script creates with ``unshare -n`` (root and msgpack only; never outside it).
* ``sil``: the in-process plant; one command and one plant tick on its virtual clock.
* ``floor``: 100 us of busy work per sample, no I/O: how much p99 the machine itself adds.

Idle CPU: a connected link receiving telemetry and heartbeats, sending nothing, for ``--idle-s``
wall seconds; the bridge process's CPU time (and the vehicle process's, when separate) divided by
wall time. Target: p99 under 2 ms on loopback. Latency percentiles depend on what else the
machine runs (the header prints the load average); the CPU time per round trip does not. On a
shared machine ``--fifo 10`` (root) runs the benchmark and its vehicle process under SCHED_FIFO,
so that other processes' time slices do not land in the p99; ``floor`` shows how much they do.
Both protocols' CRCs come from ``fastcrc`` (a dependency; pymavlink picks it up by itself, and
the header says whether it did): without it pymavlink's CRC is pure Python.
"""

from __future__ import annotations

import argparse
import asyncio
import importlib.util
import math
import os
import re
import shutil
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Coroutine
from dataclasses import dataclass
from typing import Any

from firmware_iface import ActuatorCommand, Link, open_link

_TICKS = os.sysconf("SC_CLK_TCK")


@dataclass
class Row:
    name: str
    samples: list[float]
    idle_cpu_pct: float
    vehicle_cpu_pct: float | None = None
    cpu_per_rt_us: float = 0.0

    def line(self) -> str:
        s = sorted(self.samples)
        p50, p99 = (s[min(len(s) - 1, int(q * len(s)))] * 1e3 for q in (0.5, 0.99))
        vehicle = "-" if self.vehicle_cpu_pct is None else f"{self.vehicle_cpu_pct:5.1f}"
        return (f"{self.name:<26} {len(s):>7} {p50:>8.3f} {p99:>8.3f} {s[-1] * 1e3:>8.3f} "
                f"{statistics.fmean(s) * 1e3:>8.3f} {self.cpu_per_rt_us:>10.0f} {self.idle_cpu_pct:>9.1f} "
                f"{vehicle:>10}")


def _proc_cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICKS


async def _round_trips(link: Link, samples: int) -> tuple[list[float], float]:
    """Round-trip times, s, and this process's CPU time per round trip, us."""
    cmd = ActuatorCommand(1500.0, 0.0, 0.0)
    out = []
    cpu0 = 0.0
    for i in range(samples + 50):
        if i == 50:
            cpu0 = time.process_time()
        t0 = time.perf_counter()
        await link.send_command(cmd)
        await link.next_telemetry(2.0)
        dt = time.perf_counter() - t0
        if i >= 50:  # warm-up: caches, first allocations
            out.append(dt)
        await asyncio.sleep(0.001)  # let a tick's own snapshot drain, as a control loop would
    return out, 1e6 * (time.process_time() - cpu0) / samples


async def _idle_cpu(idle_s: float, vehicle_pid: int | None = None) -> tuple[float, float | None]:
    wall0, cpu0 = time.monotonic(), time.process_time()
    veh0 = _proc_cpu_s(vehicle_pid) if vehicle_pid else None
    await asyncio.sleep(idle_s)
    wall = time.monotonic() - wall0
    own = 100.0 * (time.process_time() - cpu0) / wall
    veh = None if vehicle_pid is None or veh0 is None else 100.0 * (_proc_cpu_s(vehicle_pid) - veh0) / wall
    return own, veh


async def bench_mavlink_two_processes(samples: int, idle_s: float) -> Row:
    proc = subprocess.Popen(
        [sys.executable, "-c", "from hil.commands.sil import sil_command; sil_command()",
         "--mavlink", "udpin:127.0.0.1:0", "--reply-on-command", "--deadman", "1e9"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, stdin=subprocess.DEVNULL, text=True)
    try:
        assert proc.stderr is not None
        line = await asyncio.wait_for(asyncio.to_thread(proc.stderr.readline), 20.0)
        port = int(re.search(r"\(port (\d+)\)", line).group(1))  # type: ignore[union-attr]
        async with open_link(f"mavlink:udpout:127.0.0.1:{port}") as link:
            await link.arm()
            rtts, cpu = await _round_trips(link, samples)
            await link.disarm()
            idle, veh = await _idle_cpu(idle_s, proc.pid)
        return Row("mavlink (2 procs)", rtts, idle, veh, cpu)
    finally:
        proc.terminate()
        proc.wait(timeout=5.0)


async def _in_process(name: str, make: Callable[[object], object], url: Callable[[object], str],
                      samples: int, idle_s: float) -> Row:
    from sim.firmware import Firmware
    from sim.plant import Plant

    firmware = Firmware(Plant())
    firmware.deadman_s = math.inf  # the vehicle must not stop between two samples
    vehicle = make(firmware)
    await vehicle.start()  # type: ignore[attr-defined]
    try:
        async with open_link(url(vehicle)) as link:
            await link.arm()
            rtts, cpu = await _round_trips(link, samples)
            await link.disarm()
            idle, _ = await _idle_cpu(idle_s)
        return Row(name, rtts, idle, None, cpu)
    finally:
        await vehicle.stop()  # type: ignore[attr-defined]


async def bench_mavlink_one_process(samples: int, idle_s: float) -> Row:
    from sim.vehicle_mavlink import MavlinkVehicle

    return await _in_process(
        "mavlink (1 proc)", lambda fw: MavlinkVehicle(fw, "udpin:127.0.0.1:0", reply_on_command=True),  # type: ignore[arg-type]
        lambda v: f"mavlink:udpout:127.0.0.1:{v.local_port}", samples, idle_s)  # type: ignore[attr-defined]


async def bench_can_virtual(samples: int, idle_s: float) -> Row:
    from sim.vehicle_can import CanVehicle

    return await _in_process(
        "can virtual (1 proc)", lambda fw: CanVehicle(fw, "virtual:bench", reply_on_command=True),  # type: ignore[arg-type]
        lambda v: "can:virtual:bench", samples, idle_s)


MCAST_GROUP = "239.74.163.3"


def _only_loopback() -> bool:
    """True inside a network namespace whose only interface is loopback (checked over netlink)."""
    return [name for _, name in socket.if_nameindex()] == ["lo"]


async def bench_can_multicast(samples: int, idle_s: float) -> Row:
    """CAN over udp_multicast on a private namespace's loopback: the fd (add_reader) path, no threads."""
    if not _only_loopback():
        raise SystemExit("refusing udp_multicast outside a loopback-only network namespace")
    from sim.vehicle_can import CanVehicle

    url = f"udp_multicast:{MCAST_GROUP}"
    return await _in_process("can udp_multicast (netns)", lambda fw: CanVehicle(fw, url, reply_on_command=True),  # type: ignore[arg-type]
                             lambda v: f"can:{url}", samples, idle_s)


def _run_in_netns(args: argparse.Namespace) -> None:
    """Re-run this script for the udp_multicast row inside ``unshare -n`` (root only)."""
    setup = ("ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo && "
             f"exec {sys.executable} {os.path.abspath(__file__)} --only canmc --in-netns "
             f"--samples {args.samples} --idle-s {args.idle_s:g}")
    if os.geteuid() != 0 or shutil.which("unshare") is None or importlib.util.find_spec("msgpack") is None:
        print(f"{'can udp_multicast (netns)':<26} skipped: needs root, unshare and msgpack")
        return
    result = subprocess.run(["unshare", "-n", "sh", "-c", setup], capture_output=True, text=True, timeout=300)
    rows = [line for line in result.stdout.splitlines() if line.startswith("can udp_multicast")]
    print(rows[0] if rows else f"{'can udp_multicast (netns)':<26} failed: {result.stderr.strip()[-300:]}")


async def bench_sil(samples: int, idle_s: float) -> Row:
    link = open_link("sil:")
    link.firmware.deadman_s = math.inf  # type: ignore[attr-defined]  # no stop between two samples
    async with link:
        await link.arm()
        period = 1.0 / link.rate_hz  # type: ignore[attr-defined]
        cmd = ActuatorCommand(1500.0, 0.0, 0.0)
        out = []
        cpu0 = 0.0
        for i in range(samples + 50):
            if i == 50:
                cpu0 = time.process_time()
            t0 = time.perf_counter()
            before = link.latest_telemetry
            await link.send_command(cmd)
            await link.clock.sleep_until(link.clock.now() + period)
            assert link.latest_telemetry is not before
            if i >= 50:
                out.append(time.perf_counter() - t0)
        cpu = 1e6 * (time.process_time() - cpu0) / samples
        idle, _ = await _idle_cpu(idle_s)
    return Row("sil (virtual clock)", out, idle, None, cpu)


async def bench_floor(samples: int, idle_s: float) -> Row:
    """The machine's own jitter: a fixed 100 us of work plus one loop turn, no I/O, no threads."""
    out = []
    cpu0 = time.process_time()
    for _ in range(samples):
        t0 = time.perf_counter()
        await asyncio.sleep(0)
        while time.perf_counter() - t0 < 100e-6:
            pass
        out.append(time.perf_counter() - t0)
    return Row("floor (100 us of work)", out, 0.0, None, 1e6 * (time.process_time() - cpu0) / samples)


BENCHES: dict[str, Callable[[int, float], Coroutine[Any, Any, Row]]] = {
    "floor": bench_floor,
    "mavlink2": bench_mavlink_two_processes,
    "mavlink1": bench_mavlink_one_process,
    "can": bench_can_virtual,
    "canmc": bench_can_multicast,
    "sil": bench_sil,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=1000, help="round trips per transport")
    parser.add_argument("--idle-s", type=float, default=5.0, help="wall seconds of idle CPU measurement")
    parser.add_argument("--only", nargs="*", choices=sorted(BENCHES), help="run only these rows")
    parser.add_argument("--fifo", type=int, metavar="PRIO", default=None,
                        help="run under SCHED_FIFO at this priority (root; the vehicle process inherits it)")
    parser.add_argument("--in-netns", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.fifo is not None:
        # On a shared machine the default scheduler's time slices dominate p99; FIFO measures the link.
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
    if args.in_netns:
        print(asyncio.run(bench_can_multicast(args.samples, args.idle_s)).line())
        return
    load = os.getloadavg()
    policy = "SCHED_FIFO" if os.sched_getscheduler(0) == os.SCHED_FIFO else "SCHED_OTHER"
    try:
        from pymavlink.dialects.v20 import common as _mav

        crc = "fastcrc" if getattr(_mav, "mcrf4xx", None) is not None else "pure-Python"
    except ImportError:  # pragma: no cover - pymavlink is a dependency
        crc = "?"
    print(f"# bench_links: {args.samples} round trips per transport, idle {args.idle_s:g} s, "
          f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs, load {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}, "
          f"{policy}, MAVLink CRC {crc}")
    print(f"{'transport':<26} {'samples':>7} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'mean ms':>8} "
          f"{'CPU us/rt':>10} {'idle CPU%':>9} {'vehicle%':>10}")
    for key, bench in BENCHES.items():
        if args.only and key not in args.only:
            continue
        if key == "canmc":
            _run_in_netns(args)
            continue
        row = asyncio.run(bench(args.samples, args.idle_s))
        print(row.line(), flush=True)
    print("# round trip = send_command -> next telemetry delivered (vehicle replies to each command);"
          " CPU us/rt = this process's CPU per round trip (both ends for 1-proc rows; load-independent);"
          " idle CPU% = bridge process CPU / wall while connected and silent (100% = one core);"
          " vehicle% = the separate vehicle process, likewise")


if __name__ == "__main__":
    main()
