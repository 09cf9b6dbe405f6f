"""The three learning campaigns over several seeds, side by side with PID and the paper (prints a table).

Each campaign is ``hil campaign SCENARIO --seed N --yes`` on the embedded SIL plant, in its own run
directory under ``--out`` (re-running resumes instead of starting over). Run:

    python benchmarks/bench_campaigns.py [--seeds 3] [--episodes 10] [--scenarios waypoint depth path] [--out runs/bench]

This is long: each training iteration takes up to a minute, so 3 scenarios x 3 seeds x 10 episodes
is of the order of an hour or more on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

PAPER = {"waypoint": ("arrival_time_s", 240.2, 113.8), "depth": ("depth_rmse_m", None, None),
         "depth3": ("depth_rmse_m", None, None), "path": ("rmse_m", 1.214, 0.89)}


def spread(values: list[float | None]) -> str:
    """median [min, max] (n) of the values that exist."""
    v = [x for x in values if x is not None]
    if not v:
        return "-"
    return f"{np.median(v):.3g} [{min(v):.3g}, {max(v):.3g}] (n={len(v)})"


def main() -> None:
    """Run every campaign, then print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--scenarios", nargs="+", default=["waypoint", "depth", "path"])
    parser.add_argument("--out", type=Path, default=Path("runs/bench"))
    args = parser.parse_args()
    summaries: dict[str, list[dict]] = {}
    for name in args.scenarios:
        for seed in range(args.seeds):
            run = args.out / f"{name}-s{seed}"
            t0 = time.perf_counter()
            proc = subprocess.run([sys.executable, "-m", "hil.cli", "campaign", name, "--seed", str(seed), "--episodes",
                                   str(args.episodes), "--run-dir", str(run), "--yes"], capture_output=True, text=True)
            wall = time.perf_counter() - t0
            if proc.returncode != 0:
                print(f"{name} seed {seed}: FAILED ({proc.stderr.strip().splitlines()[-1:]})")
                continue
            summary = json.loads((run / "summary.json").read_text())
            summary["_wall_s"] = wall
            summaries.setdefault(name, []).append(summary)
            print(f"{name} seed {seed}: done in {wall:.0f} s")
    print()
    print(f"learning campaigns, {args.seeds} seeds, {args.episodes} learning dives each; median [min, max]")
    print(f"{'scenario':>9} {'metric':>15} {'PID':>28} {'PILCO best tested':>28} {'first success':>22} {'train s/iter':>22}  paper PID / PILCO")
    for name, rows in summaries.items():
        metric, paper_pid, paper_pilco = PAPER[name]
        pid = [(r.get("pid") or {}).get(metric) for r in rows]
        best = [(r.get("pilco_best") or {}).get(metric) for r in rows]
        first = [r.get("first_success_episode") for r in rows]
        train = [e["train_seconds"] for r in rows for e in r["episodes"] if e.get("train_seconds")]
        print(f"{name:>9} {metric:>15} {spread(pid):>28} {spread(best):>28} {spread(first):>22} {spread(train):>22}  "
              f"{paper_pid} / {paper_pilco}")
        successes = sum(r.get("first_success_episode") is not None for r in rows)
        print(f"{'':>9} {'':>15} successful campaigns: {successes}/{len(rows)}; "
              f"aborted learning dives: {sum(e['aborted'] for r in rows for e in r['episodes'])}")


if __name__ == "__main__":
    main()
