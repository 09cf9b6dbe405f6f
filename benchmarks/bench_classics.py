"""The classic swing-ups over seeds: trials to success, experience and wall time (prints figures; not a test).

    python benchmarks/bench_classics.py --seeds 5                     # pendulum and cart-pole, seeds 1-5
    python benchmarks/bench_classics.py --seeds 5 --init-std 0.03     # a start distribution as narrow as a real one
    python benchmarks/bench_classics.py --seeds 5 --variant           # other physical constants (heavy / long)
    python benchmarks/bench_classics.py --system cartpole --seeds 3 --jobs 2

Each (system, seed) runs ``examples/pendulum.py`` or ``examples/cartpole.py``'s problem in its own
process (``--jobs`` at a time, each pinned to one XLA/BLAS thread), with one random episode and at
most ``--trials`` PILCO trials; a run succeeds when the tip stays within 0.2 m of upright over the
last second of an episode. Targets: cart-pole solved on at least 4 of 5 seeds within 15 trials with
a median of at most 10; the pendulum on 5 of 5 within 6.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VARIANT = {"pendulum": "heavy", "cartpole": "long"}
"""The other physical constants of each system (``--variant``): see the examples' VARIANTS."""


def run_one(system: str, seed: int, trials: int, init_std: float, variant: str) -> dict:
    """One run in this process: the example's problem, returns ``_swingup.solve``'s figures."""
    sys.path.insert(0, str(ROOT / "examples"))
    module = __import__(system)
    from _swingup import solve

    def report(rec: Any, elapsed: float) -> None:  # progress on stderr (the parent's --logs)
        print(f"trial {rec.trial}: predicted {rec.opt.initial_value:.2f} -> {rec.opt.value:.2f}, actual {rec.episode_cost:.2f}, "
              f"{rec.opt.n_evals} evals, stages {rec.opt.stages}, start {rec.opt.restart} [{elapsed:.0f} s]",
              file=sys.stderr, flush=True)

    out = solve(module.problem(variant), seed, trials=trials, maxiter=150, init_std=init_std, report=report)
    return {"system": system, "variant": variant, "seed": seed, **out}


def _spawn(system: str, seed: int, args: argparse.Namespace, variant: str) -> dict:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"}
    cmd = [sys.executable, __file__, "--one", system, str(seed), "--trials", str(args.trials),
           "--init-std", str(args.init_std), "--variant-name", variant]
    log = Path(args.logs) / f"{system}-{variant}-std{args.init_std:g}-s{seed}.log" if args.logs else None
    if log is not None:
        log.parent.mkdir(parents=True, exist_ok=True)
    with open(log or os.devnull, "w") as err:
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=err, text=True, env=env, cwd=ROOT)
    if proc.returncode != 0:
        tail = log.read_text()[-1500:] if log is not None else "(run with --logs DIR to see its output)"
        return {"system": system, "variant": variant, "seed": seed, "error": tail}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds 1..N")
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--system", choices=["pendulum", "cartpole", "both"], default="both")
    ap.add_argument("--trials", type=int, default=15)
    ap.add_argument("--init-std", type=float, default=0.1, help="std of the start distribution (each state)")
    ap.add_argument("--variant", action="store_true", help="the other physical constants (pendulum heavy, cart-pole long)")
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time (one thread each)")
    ap.add_argument("--logs", default=None, help="directory for each run's per-trial progress")
    ap.add_argument("--one", nargs=2, metavar=("SYSTEM", "SEED"), help=argparse.SUPPRESS)
    ap.add_argument("--variant-name", default="matlab", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(run_one(args.one[0], int(args.one[1]), args.trials, args.init_std, args.variant_name)))
        return
    systems = ["pendulum", "cartpole"] if args.system == "both" else [args.system]
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    print(f"classics: seeds {list(seeds)}, at most {args.trials} trials, start std {args.init_std:g}, "
          f"{'variant constants' if args.variant else 'MATLAB constants'}, {args.jobs} job(s); "
          f"load avg {os.getloadavg()[0]:.1f}", flush=True)
    t0 = time.perf_counter()
    jobs = [(s, seed, VARIANT[s] if args.variant else "matlab") for s in systems for seed in seeds]
    with ThreadPoolExecutor(max_workers=max(args.jobs, 1)) as pool:
        results = list(pool.map(lambda j: _spawn(j[0], j[1], args, j[2]), jobs))
    print(f"{'system':<18}{'seed':>5}{'solved':>8}{'trials':>7}{'exp s':>7}{'wall s':>8}{'tip m':>7}  numerics")
    for r in results:
        if "error" in r:
            print(f"{r['system'] + '/' + r['variant']:<18}{r['seed']:>5}  failed: {r['error']}")
            continue
        nums = {k: v for k, v in r["numerics"].items() if v}
        print(f"{r['system'] + '/' + r['variant']:<18}{r['seed']:>5}{'yes' if r['solved'] else 'NO':>8}{r['trials']:>7}"
              f"{r['experience_s']:>7.0f}{r['wall_s']:>8.0f}{r['final_tip_m']:>7.2f}  {nums or '-'}")
    for s in systems:
        rs = [r for r in results if r["system"] == s and "error" not in r]
        solved = [r["trials"] for r in rs if r["solved"]]
        # an unsolved run counts as more than the trial limit in the median
        med = float(np.median([r["trials"] if r["solved"] else args.trials + 1 for r in rs])) if rs else float("nan")
        print(f"{s}: solved {len(solved)} of {len(rs)}, trials to success {sorted(solved)}, median "
              f"{med:g}{' (unsolved counted as ' + str(args.trials + 1) + ')' if len(solved) < len(rs) else ''}, "
              f"wall {sum(r['wall_s'] for r in rs):.0f} s")
    print(f"total wall {time.perf_counter() - t0:.0f} s, load avg at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
