"""Episode loop jitter at 10 Hz over MAVLink on loopback, and the CPU cost of logging and of the live
Foxglove view (prints figures).

Starts the SIL plant as a vehicle in its own process (``hil sil --mavlink udpin:...``), connects the
episode manager over ``mavlink:udpout:...`` and flies a real-time dive with a constant command:
with the MCAP log and the live Foxglove server with one subscriber (a separate process subscribed to
every topic), with the MCAP log only, and without a log. Run:

    python benchmarks/bench_episode.py [--seconds 30]

Targets (issues 4 and 22): p99 jitter under 2 ms, with and without the live server.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from firmware_iface.messages import ActuatorCommand
from firmware_iface.registry import open_link
from hil.control.constant import ConstantController
from hil.episode.session import run_dive
from hil.foxglove.address import ServerAddress
from hil.foxglove.dive_scene import DiveScene
from hil.safety.config import load_envelope

SUBSCRIBER = Path(__file__).with_name("foxglove_subscriber.py")


def free_udp_port() -> int:
    """A free UDP port on 127.0.0.1."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


async def one_dive(port: int, seconds: float, log_path: Path | None, sink=None) -> tuple[dict, float, float]:
    """Fly one real-time dive (with the scene topics when logged); returns (results, process CPU s, wall s)."""
    link = open_link(f"mavlink:udpout:127.0.0.1:{port}")
    env = load_envelope().with_limits(max_duration_s=seconds + 30)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    try:
        result = await run_dive(link, ConstantController(ActuatorCommand(1200.0, 0.0, 0.0)), env, rate_hz=10.0,
                                duration_s=seconds, log_path=log_path, metadata={"benchmark": "jitter"},
                                scene=DiveScene(env) if log_path is not None else None, sink=sink)
    finally:
        await link.close()
    return ({"outcome": result.outcome.value, "reason": result.reason, "ticks": result.ticks,
             "late": result.late_ticks, "p50": result.jitter_p50_s, "p99": result.jitter_p99_s},
            time.process_time() - cpu0, time.perf_counter() - wall0)


def main() -> None:
    """Run both dives and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="length of each dive, s")
    parser.add_argument("--fifo", type=int, default=0, metavar="PRIO",
                        help="run the operator process under SCHED_FIFO at this priority (root; 0: default scheduler)")
    args = parser.parse_args()
    if args.fifo:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
    rows = []
    notes = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, log, live in (("log + live view", Path(tmp) / "live.mcap", True),
                                 ("with MCAP log", Path(tmp) / "dive.mcap", False), ("without log", None, False)):
            port = free_udp_port()
            vehicle = subprocess.Popen([sys.executable, "-m", "hil.cli", "sil", "--mavlink", f"udpin:127.0.0.1:{port}",
                                        "--depth", "3", "--duration", str(args.seconds + 40)],
                                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            server = viewer = None
            try:
                if live:
                    server, viewer = start_live_view()
                time.sleep(3.0)  # the vehicle process imports and binds its port
                res, cpu, wall = asyncio.run(one_dive(port, args.seconds, log, server))
            finally:
                vehicle.terminate()
                vehicle.wait(10)
                if server is not None:
                    server.close()
                    out, _ = viewer.communicate(timeout=30)
                    s = server.stats
                    notes.append(f"live view: {s.published} messages sent, {s.dropped} dropped, {s.errors} failed; "
                                 f"the subscriber {out.strip().splitlines()[-1]}")
            rows.append((label, res, cpu, wall))
    sched = f"SCHED_FIFO {args.fifo}" if args.fifo else "default scheduler"
    print(f"episode loop at 10 Hz over MAVLink (udpout -> udpin on 127.0.0.1), {args.seconds:g} s real-time dives, "
          f"{sched}, load average {os.getloadavg()[0]:.1f}")
    print(f"{'':>15} {'ticks':>6} {'late':>5} {'p50 ms':>8} {'p99 ms':>8} {'CPU s':>7} {'CPU %':>6}  outcome")
    for label, res, cpu, wall in rows:
        print(f"{label:>15} {res['ticks']:>6} {res['late']:>5} {1e3 * res['p50']:>8.3f} {1e3 * res['p99']:>8.3f} "
              f"{cpu:>7.2f} {100 * cpu / wall:>5.1f}%  {res['outcome']}: {res['reason']}")
    (_, r_live, cpu_live, _), (_, r_log, cpu_log, _), (_, r_no, cpu_no, _) = rows
    per_tick = (cpu_log - cpu_no) / max(r_log["ticks"], 1)
    print(f"CPU cost of logging: {1e6 * per_tick:.0f} us per tick ({100 * per_tick / 0.1:.2f} % of the 100 ms period); "
          f"operator process CPU with/without log: {cpu_log / max(cpu_no, 1e-9):.2f}x")
    live_tick = (cpu_live - cpu_log) / max(r_live["ticks"], 1)
    print(f"CPU cost of the live view: {1e6 * live_tick:.0f} us per tick")
    for note in notes:
        print(note)
    print("target: p99 jitter < 2 ms")


def start_live_view():
    """A live server on a free loopback port and one subscriber process, once it has subscribed."""
    from hil.foxglove.live import LiveServer
    from hil.logs.scene_schemas import ALL_TOPICS

    server = LiveServer(ServerAddress("127.0.0.1", 0))
    for topic in ALL_TOPICS:  # advertised before the dive, so the subscriber has them all from the start
        server.add_topic(topic)
    viewer = subprocess.Popen([sys.executable, str(SUBSCRIBER), server.url], stdout=subprocess.PIPE, text=True)
    line = viewer.stdout.readline()  # blocks until the subscriber subscribed (or died)
    if not line.startswith("subscribed"):
        server.close()
        raise RuntimeError(f"the subscriber did not subscribe: {line!r}")
    return server, viewer


if __name__ == "__main__":
    main()
