"""Campaigns one after another against the same campaigns through ``hil sweep``, side by side (prints figures).

Both halves run the same campaigns (scenarios x seeds, the same ``--set`` overrides) in fresh
folders under ``--out``: first ``hil campaign`` for each in turn, then one ``hil sweep`` with one CPU
per campaign. The ratio is sweep wall time over sequential wall time. It stays above 1/N on N
cores: a campaign run alone already uses more than one core, and unequal campaigns leave workers
idle at the end (docs/sweeps.md, "Measured").

Before either half is timed, one campaign per scenario runs untimed (``--no-warm-up``: not), so
that both halves load their programs from JAX's persistent cache: otherwise the half that runs
first pays every compile and the other none (a sweep worker's programs are the same cache
entries as ``hil campaign``'s). Run:

    python benchmarks/bench_sweep.py [--scenarios waypoint depth] [--seeds 2] [--episodes 3]
        [--set training.duration_s=6 ...] [--out runs/bench-sweep] [--no-warm-up]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path


def main() -> None:
    """Run both halves and print their wall times and the ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenarios", nargs="+", default=["waypoint", "depth"])
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--set", dest="sets", action="append", default=None, metavar="KEY=VALUE")
    parser.add_argument("--out", type=Path, default=Path("runs/bench-sweep"))
    parser.add_argument("--no-warm-up", dest="warm_up", action="store_false",
                        help="time the halves with whatever the compilation cache holds")
    args = parser.parse_args()
    sets = args.sets if args.sets is not None else ["training.duration_s=6", "training.policy_iterations=10"]
    shutil.rmtree(args.out, ignore_errors=True)
    seq, par = args.out / "sequential", args.out / "sweep"
    # The sequential half runs the sweep's own variant files, so both fly exactly the same campaigns.
    plan = [sys.executable, "-m", "hil.cli", "sweep", *args.scenarios, "--seeds", str(args.seeds),
            "--episodes", str(args.episodes), "--out", str(par), *(x for kv in sets for x in ("--set", kv))]
    def campaign(scenario: str, seed: int, run_dir: Path) -> None:
        variant = seq / "scenarios" / f"{scenario}.toml"
        if not variant.exists():
            _write_variant(scenario, sets, variant)
        subprocess.run([sys.executable, "-m", "hil.cli", "campaign", str(variant), "--seed", str(seed),
                        "--episodes", str(args.episodes), "--run-dir", str(run_dir), "--yes"],
                       check=True, capture_output=True)

    if args.warm_up:
        t0 = time.perf_counter()
        for scenario in args.scenarios:
            campaign(scenario, 0, args.out / "warm-up" / scenario)
        print(f"  warm-up, one campaign per scenario (untimed): {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    for scenario in args.scenarios:
        for seed in range(args.seeds):
            campaign(scenario, seed, seq / f"{scenario}-s{seed}")
    sequential = time.perf_counter() - t0
    t0 = time.perf_counter()
    subprocess.run(plan, check=True, capture_output=True)
    sweep = time.perf_counter() - t0
    n = len(args.scenarios) * args.seeds
    same = all(json.loads((seq / f"{s}-s{k}" / "summary.json").read_text())["pid"]
               == json.loads((par / f"{s}-s{k}" / "summary.json").read_text())["pid"]
               for s in args.scenarios for k in range(args.seeds))
    print(f"{n} campaigns of {args.episodes} dives ({', '.join(sets)})")
    print(f"  one after another (hil campaign): {sequential:7.1f} s")
    print(f"  hil sweep (1 CPU each)          : {sweep:7.1f} s")
    print(f"  ratio sweep / sequential        : {sweep / sequential:7.2f}   (same PID baselines: {same})")


def _write_variant(scenario: str, sets: list[str], path: Path) -> None:
    import tomli_w

    from hil.commands.overrides import apply, parse_override
    from hil.scenario import scenario_data

    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(tomli_w.dumps(apply(scenario_data(scenario)[0], [parse_override(kv) for kv in sets], scenario)))


if __name__ == "__main__":
    main()
