"""Plant speed as a real-time factor at the paper's control rates (prints figures; not a test).

Each control tick does what an episode does to the plant: apply a command, advance one control
period (RK4 substeps of dt), take a noisy sensor snapshot. Run:

    python benchmarks/bench_plant.py [--seconds 300]

Target (issue 2): at least 500x real time on one core. The loop is single-threaded pure Python.
"""

from __future__ import annotations

import argparse
import math
import os
import time

from firmware_iface.messages import ActuatorCommand
from sim.plant import Plant
from sim.sensors import SensorConfig


def real_time_factor(rate_hz: float, dt: float, sim_seconds: float, repeats: int = 3) -> tuple[float, float]:
    """Best-of-``repeats`` real-time factor and RK4 steps per wall second."""
    best = math.inf
    period = 1.0 / rate_hz
    ticks = int(sim_seconds * rate_hz)
    for _ in range(repeats):
        plant = Plant(sensors=SensorConfig.uniform(0.005), dt=dt, seed=1)
        plant.reset(eta=[0, 0, 5, 0, 0, 0], nu=[1.0, 0, 0, 0, 0, 0])
        start = time.perf_counter()
        for k in range(ticks):
            # A varying command so nothing is trivially constant.
            plant.apply(ActuatorCommand(2500.0, 0.1 * math.sin(0.05 * k), 0.05 * math.cos(0.03 * k)))
            plant.advance(period)
            plant.measure()
        best = min(best, time.perf_counter() - start)
    return sim_seconds / best, sim_seconds / dt / best


def main() -> None:
    """Print the real-time factor for 5 Hz and 10 Hz control at two RK4 steps."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=300.0, help="simulated seconds per measurement")
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core, as the target says
    print(f"plant real-time factor, one core, {args.seconds:g} s simulated, best of 3")
    print(f"{'control rate':>12} {'RK4 dt':>8} {'RTF':>8} {'RK4 steps/s':>12}")
    for rate in (5.0, 10.0):
        for dt in (0.05, 0.025):
            rtf, steps = real_time_factor(rate, dt, args.seconds)
            print(f"{rate:>10g} Hz {dt:>8g} {rtf:>7.0f}x {steps:>12.0f}")
    print("target: >= 500x at the default dt = 0.05 s; Fossen's REMUS model: 30-45x on these machines")


if __name__ == "__main__":
    main()
