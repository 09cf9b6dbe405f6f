"""The paper's three tasks with the PID baselines, through the episode manager, over seeds (prints a table).

Each dive is ``hil dive --scenario S --controller pid --seed N`` in effect (virtual time, the
scenario's noise), with the navigation filter in front of the PID and without it (raw readings, as
the paper's PID saw the vehicle). Run:

    python benchmarks/bench_scenarios.py [--seeds 5] [--scenarios waypoint depth depth3 path]
"""

from __future__ import annotations

import argparse
import asyncio
import tempfile
from pathlib import Path

import numpy as np

from hil.commands.compose import make_link
from hil.episode.session import run_dive
from hil.navigation.ekf import NavNoise
from hil.safety.config import load_envelope, tightened_by
from hil.scenario import load_scenario

PAPER = {"waypoint": "PID 240.2 s (PILCO 113.8 s)", "depth": "holds 5 m", "depth3": "holds 5 m", "path": "LOS-PID 1.214 m (PILCO 0.89 m)"}


def dive(name: str, seed: int, navigation: str, log_dir: Path) -> dict:
    """One PID dive; its task metrics and outcome."""
    sc = load_scenario(name)
    env = tightened_by(load_envelope(), sc.envelope)
    ctrl = sc.make_controller("pid")
    duration = sc.duration_s("test")
    result = asyncio.run(run_dive(
        make_link("sil:", scenario=sc, seed=seed), ctrl, env, rate_hz=sc.control_rate_hz, duration_s=duration,
        log_path=log_dir / f"{name}-{navigation}-{seed}.mcap", metadata={"scenario": name, "seed": seed},
        nav_noise=NavNoise.uniform(sc.noise_variance), raw_navigation=navigation == "raw",
        metrics=sc.metrics,
    ))  # fmt: skip
    return {"outcome": result.outcome.value, "aborted": result.abort is not None, **sc.metrics(result)}


def stats(values: list[float]) -> str:
    """median [min, max]."""
    v = [x for x in values if x is not None]
    if not v:
        return "-"
    return f"{np.median(v):.3g} [{min(v):.3g}, {max(v):.3g}]"


def main() -> None:
    """Run and print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--scenarios", nargs="+", default=["waypoint", "depth", "depth3", "path"])
    args = parser.parse_args()
    print(f"PID baselines through the episode manager, {args.seeds} seeds, paper noise; median [min, max]")
    print(f"{'scenario':>9} {'nav':>4} {'arrived':>8} {'arrival s':>22} {'depth RMSE m':>22} {'path RMSE m':>22} {'aborts':>6}  paper")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.scenarios:
            for nav in ("ekf", "raw"):
                rows = [dive(name, seed, nav, Path(tmp)) for seed in range(args.seeds)]
                arrived = sum(bool(r.get("reached_all_targets")) for r in rows)
                kind_path = name == "path"
                print(f"{name:>9} {nav:>4} {'-' if kind_path else f'{arrived}/{len(rows)}':>8} "
                      f"{stats([r.get('arrival_time_s') for r in rows]):>22} {stats([r.get('depth_rmse_m') for r in rows]):>22} "
                      f"{stats([r.get('rmse_m') for r in rows]):>22} {sum(r['aborted'] for r in rows):>6}  {PAPER[name]}")


if __name__ == "__main__":
    main()
