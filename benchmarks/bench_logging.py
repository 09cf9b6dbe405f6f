"""CPU cost and file size of episode logging at a 10 Hz control tick.

Run: ``python benchmarks/bench_logging.py [--minutes 10] [--rate-hz 10]``

Each tick writes what the episode manager writes every tick: raw telemetry, filtered telemetry
(12 states + a 12-element covariance diagonal), the requested and the applied command,
controller internals (8 values) and the pose. The "full" variant adds loop timing every tick,
link health and vehicle status at 1 Hz and an envelope event every 5 s. The inputs are built
before the clock starts (building them is the caller's cost) and carry sensor-like noise, so
the compression ratio is not flattered by constant values.

Printed: CPU time per tick (process time, so other load on the machine does not count), the
share of the control period, per-tick wall-time percentiles (chunk writes make the tail), file
size per minute of dive, and the time to read the file back and to recover it.
"""

from __future__ import annotations

import argparse
import math
import pathlib
import statistics
import tempfile
import time

import numpy as np

from firmware_iface.link import LinkHealth
from firmware_iface.messages import ActuatorCommand, ArmState, Telemetry, VehicleStatus
from hil.logs import EpisodeLogWriter, read_episode, recover
from hil.logs.writer import DEFAULT_MAX_CHUNK_SPAN_S

STATE = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")


def make_inputs(n: int, dt: float, seed: int = 0) -> list[tuple]:
    """Per tick: (t, Telemetry, state dict, requested, applied, internals, pose args)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        t = i * dt
        noise = rng.normal(0.0, 1e-3, 16)
        s = {
            "x": 1.5 * t, "y": 2.0 * math.sin(t / 30), "z": 5.0 + 0.3 * math.sin(t / 7) + noise[0],
            "phi": 0.02 * math.sin(t) + noise[1], "theta": 0.05 * math.sin(t / 5) + noise[2],
            "psi": math.atan2(math.sin(t / 60), math.cos(t / 60)), "u": 1.5 + noise[3], "v": noise[4],
            "w": noise[5], "p": noise[6], "q": noise[7], "r": 1 / 60 + noise[8],
        }
        tel = Telemetry(
            time_s=1000.0 + t, depth_m=s["z"] + noise[9], roll_rad=s["phi"], pitch_rad=s["theta"],
            yaw_rad=s["psi"], p_rad_s=s["p"], q_rad_s=s["q"], r_rad_s=s["r"], u_m_s=s["u"],
            v_m_s=s["v"], w_m_s=s["w"],
            north_m=s["x"] + noise[10] if i % 10 == 0 else None, east_m=s["y"] if i % 10 == 0 else None,
            propeller_rpm=1500.0 + 5 * noise[11], rudder_rad=0.02 + noise[12], elevator_rad=0.05 + noise[13],
        )
        requested = ActuatorCommand(1500.0, float(np.clip(0.6 * math.sin(t / 3), -0.5, 0.5)), 0.05 + noise[14], t)
        applied = ActuatorCommand(1500.0, float(np.clip(requested.rudder_rad, -0.3, 0.3)), requested.elevator_rad, t)
        internals = {"z_ref": 5.0, "psi_ref": 0.0, "e_z": 5.0 - s["z"], "e_psi": -s["psi"],
                     "i_z": 0.01 * i % 1.0, "i_psi": noise[15], "theta_ref": 0.1 * noise[0], "cost": abs(noise[1])}
        out.append((t, tel, {**s, "P_diag": list(np.abs(rng.normal(0.01, 0.001, 12)))}, requested, applied,
                    internals, (s["x"], s["y"], s["z"], s["phi"], s["theta"], s["psi"])))
    return out


def run(path: pathlib.Path, inputs: list[tuple], *, full: bool, flush_every: int | None,
        span_s: float | None = None) -> dict[str, float]:
    """Write one episode; returns CPU time per tick and wall-time percentiles (µs).

    ``span_s`` replaces the writer's chunk span (None: its default, the shipped setting).
    """
    health = LinkHealth(True, 0.05, {"telemetry": 10.0, "status": 1.0}, rx_count=100, tx_count=100)
    status = VehicleStatus(0.0, ArmState.ARMED)
    per_tick, per_tick_cpu = [], []
    cpu0 = time.process_time()
    kwargs = {} if span_s is None else {"max_chunk_span_s": span_s}
    with EpisodeLogWriter(path, {"scenario": "bench", "seed": 0, "controller": {"name": "pid", "hash": "x"}},
                          **kwargs) as log:
        for i, (t, tel, state, req, app, internals, pose) in enumerate(inputs):
            w0, c0 = time.perf_counter_ns(), time.thread_time_ns()
            log.telemetry_raw(t, tel)
            log.telemetry_filtered(t, state)
            log.command_requested(t, req)
            log.command_applied(t, app)
            log.controller_internals(t, internals)
            log.pose(t, *pose)
            if full:
                log.loop_timing(t, {"period_s": 0.1, "jitter_s": 1e-4, "compute_s": 2e-3, "overruns": 0})
                if i % 10 == 0:
                    log.link_health(t, health)
                    log.vehicle_status(t, status)
                if i % 50 == 0:
                    log.event(t, "warning", "envelope.rudder_clip", "rudder clipped", {"limit_rad": 0.3})
            if flush_every and (i + 1) % flush_every == 0:
                log.flush()
            per_tick_cpu.append(time.thread_time_ns() - c0)
            per_tick.append(time.perf_counter_ns() - w0)
        log.set_results({"rmse_depth_m": 0.1, "cost": 1.0})
    cpu = time.process_time() - cpu0  # includes close(): summary and index
    q = statistics.quantiles(per_tick_cpu, n=100)
    return {"cpu_us": cpu / len(inputs) * 1e6, "p50_us": q[49] / 1e3, "p99_us": q[98] / 1e3,
            "max_us": max(per_tick_cpu) / 1e3, "wall_p99_us": statistics.quantiles(per_tick, n=100)[98] / 1e3,
            "wall_max_us": max(per_tick) / 1e3}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=10.0, help="dive length, min")
    parser.add_argument("--rate-hz", type=float, default=10.0, help="control tick rate, Hz")
    args = parser.parse_args()
    dt = 1.0 / args.rate_hz
    n = int(round(args.minutes * 60 * args.rate_hz))
    inputs = make_inputs(n, dt)
    print(f"episode logging benchmark: {args.minutes:g} min dive, {args.rate_hz:g} Hz tick ({n} ticks), "
          f"period {dt * 1e3:.0f} ms")
    print("CPU/tick: process CPU time over the dive (close() included) / ticks; p50/p99/max: CPU time of one")
    print("tick (thread time); wall p99/max: the same ticks on the wall clock (includes being descheduled).")
    print(f"chunks close at {DEFAULT_MAX_CHUNK_SPAN_S:g} s of episode time (the kill-loss bound) unless a row says otherwise")
    print(f"{'variant':<44}{'CPU/tick':>10}{'% period':>9}{'p50':>9}{'p99':>9}{'max':>9}"
          f"{'wall p99':>10}{'wall max':>10}{'MB/min':>8}{'msgs':>7}")
    with tempfile.TemporaryDirectory() as tmp:
        for label, full, flush_every, span_s in (
            ("basic tick (6 messages)", False, None, None),
            ("full tick (+timing, health, events)", True, None, None),
            ("full tick + flush() every 1 s", True, int(args.rate_hz), None),
            ("full tick, 10 s chunk span (the old default)", True, None, 10.0),
        ):
            path = pathlib.Path(tmp) / (f"{label[:4]}.mcap" if span_s is None else f"span{span_s:g}.mcap")
            r = run(path, inputs, full=full, flush_every=flush_every, span_s=span_s)
            size_mb_min = path.stat().st_size / 1e6 / args.minutes
            msgs = sum(read_episode(path).message_counts.values())
            print(f"{label:<44}{r['cpu_us']:>7.0f} µs{r['cpu_us'] / (dt * 1e6) * 100:>8.2f}%"
                  f"{r['p50_us']:>6.0f} µs{r['p99_us']:>6.0f} µs{r['max_us']:>6.0f} µs"
                  f"{r['wall_p99_us']:>7.0f} µs{r['wall_max_us']:>7.0f} µs{size_mb_min:>8.3f}{msgs:>7}")
        path = pathlib.Path(tmp) / "full.mcap"
        t0 = time.perf_counter()
        ep = read_episode(path)
        read_s = time.perf_counter() - t0
        data = path.read_bytes()
        cut = pathlib.Path(tmp) / "cut.mcap"
        cut.write_bytes(data[: len(data) * 2 // 3])
        t0 = time.perf_counter()
        report = recover(cut)
        recover_s = time.perf_counter() - t0
        print(f"read_episode (full tick file, {sum(ep.message_counts.values())} msgs): {read_s * 1e3:.0f} ms; "
              f"recover of a file cut at 2/3: {recover_s * 1e3:.0f} ms, kept {report.messages_kept} msgs")


if __name__ == "__main__":
    main()
