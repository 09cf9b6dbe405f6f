"""The three learning campaigns over several seeds, side by side with PID and the paper (prints a table).

Each campaign is ``hil campaign SCENARIO --seed N --yes`` on the embedded SIL plant, in its own run
directory under ``--out`` (re-running resumes instead of starting over). Run:

    python benchmarks/bench_campaigns.py [--seeds 3] [--first-seed 0] [--episodes 10] [--jobs 2]
        [--scenarios waypoint depth path] [--out runs/bench] [-- HIL_CAMPAIGN_OPTIONS...]

This is long: each training iteration takes up to a minute, so 3 scenarios x 3 seeds x 10 episodes
is of the order of an hour or more on 2 cores.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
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
    parser.add_argument("--jobs", type=int, default=1, help="Campaigns run at once (one per core at most).")
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--report-only", action="store_true",
                        help="Run nothing: print the table from the run directories' summary.json files.")
    parser.add_argument("campaign_args", nargs="*", help="Passed on to hil campaign (after --), e.g. -- --policy-seconds 0")
    args = parser.parse_args()
    runs = [(name, seed) for name in args.scenarios for seed in range(args.first_seed, args.first_seed + args.seeds)]

    def one(name: str, seed: int) -> tuple[str, int, dict | None, str]:
        run = args.out / f"{name}-s{seed}"
        if args.report_only:
            if not (run / "summary.json").exists():
                return name, seed, None, f"no {run / 'summary.json'}"
            return name, seed, json.loads((run / "summary.json").read_text()), "read"
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "hil.cli", "campaign", name, "--seed", str(seed), "--episodes",
                               str(args.episodes), "--run-dir", str(run), "--yes", *args.campaign_args],
                              capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            return name, seed, None, f"FAILED ({proc.stderr.strip().splitlines()[-1:]})"
        summary = json.loads((run / "summary.json").read_text())
        summary["_wall_s"] = wall
        return name, seed, summary, f"done in {wall:.0f} s"

    summaries: dict[str, list[dict]] = {}
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for name, seed, summary, status in pool.map(lambda r: one(*r), runs):
            print(f"{name} seed {seed}: {status}", flush=True)
            if summary is not None:
                summaries.setdefault(name, []).append(summary)
    print()
    print(f"learning campaigns, {args.seeds} seeds, {args.episodes} learning dives each; median [min, max]")
    print(f"{'scenario':>9} {'metric':>15} {'PID':>28} {'PILCO best tested':>28} {'best completed test':>28} "
          f"{'first success':>22} {'train s/iter':>22}  paper PID / PILCO")
    for name, rows in summaries.items():
        metric, paper_pid, paper_pilco = PAPER[name]
        pid = [(r.get("pid") or {}).get(metric) for r in rows]
        best = [(r.get("pilco_best") or {}).get(metric) for r in rows]
        # "best tested" falls back on a test the envelope cut short; this column never does.
        completed = [min((e[metric] for e in r["episodes"] if e["controller"] == "policy" and not e.get("test_aborted")
                          and e.get(metric) is not None), default=None) for r in rows]
        first = [r.get("first_success_episode") for r in rows]
        train = [e["train_seconds"] for r in rows for e in r["episodes"] if e.get("train_seconds")]
        print(f"{name:>9} {metric:>15} {spread(pid):>28} {spread(best):>28} {spread(completed):>28} "
              f"{spread(first):>22} {spread(train):>22}  "
              f"{paper_pid} / {paper_pilco}")
        successes = sum(r.get("first_success_episode") is not None for r in rows)
        tests = [e for r in rows for e in r["episodes"] if e["controller"] == "policy"]
        print(f"{'':>9} {'':>15} successful campaigns: {successes}/{len(rows)}; policy tests completed: "
              f"{sum(not e.get('test_aborted') for e in tests)}/{len(tests)}; "
              f"aborted learning dives: {sum(e['aborted'] for r in rows for e in r['episodes'])}")


if __name__ == "__main__":
    main()
