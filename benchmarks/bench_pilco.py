"""Benchmark of the PILCO library at the MULLAYA scenario sizes (prints figures; not a test).

    python benchmarks/bench_pilco.py                 # all cases, each in its own process
    python benchmarks/bench_pilco.py --case 2        # one case
    python benchmarks/bench_pilco.py --maxiter 40    # policy-optimisation iterations per case
    python benchmarks/bench_pilco.py --budget 0      # no wall-clock cap on the optimisation

For each case: time of the GP fit, compile time and median time of one gradient of the expected
return (value_and_grad through the lax.scan rollout), one training iteration (GP fit plus
at most ``--maxiter`` L-BFGS-B iterations within ``--budget`` seconds, the campaigns' cap; compile
excluded: it happens once per shape and process), the projection to 100 iterations without a cap,
and the peak resident memory of the process (each case runs in a fresh process). Data are synthetic
transitions of a smooth random nonlinear system (state 3-7, actions 3). Target: at most 60 s per
training iteration.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

from hil.learning.settings import POLICY_TIME_BUDGET_S

# (label, state dim E, actions F, points n, horizon H, sparse threshold, inducing m)
# The issue's sizes (state 3-4), then the campaigns' own learning states (the paper's errors plus
# q, r and the previous propeller action: 6 and 7), each at the scenario defaults (FITC above 400
# points), then the paper's limit taken literally (a full GP up to 1000 points) for reference.
CASES = [
    ("issue: 5 Hz, FITC m=200", 4, 3, 1000, 60, 400, 200),
    ("issue: 10 Hz, FITC m=100", 4, 3, 1000, 200, 400, 100),
    ("waypoint 5 Hz, FITC m=200", 6, 3, 1000, 60, 400, 200),
    ("depth 5 Hz, FITC m=200", 7, 3, 1000, 60, 400, 200),
    ("LOS 10 Hz, FITC m=100", 6, 3, 1000, 200, 400, 100),
    ("full GP, n=400 (limit)", 4, 3, 400, 60, 400, 0),
    ("paper limit: full n=1000", 4, 3, 1000, 60, 1000, 0),
]
N_CENTRES = 10
"""RBF centres, as in the campaigns (hil/learning/train.py) and MATLAB PILCO's cart-pole."""


def _synthetic(rng: np.random.Generator, e: int, f: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = rng.standard_normal((e, e)) * 0.5
    b = rng.standard_normal((e, f)) * 0.5
    x = rng.standard_normal((n, e))
    u = rng.uniform(-1.0, 1.0, (n, f))
    dx = 0.2 * np.tanh(x @ a.T + u @ b.T) - 0.05 * x + 0.01 * rng.standard_normal((n, e))
    return x, u, x + dx


def run_case(i: int, maxiter: int, budget: float | None) -> dict:
    """Run one case in this process; returns the figures."""
    from hil.pilco import Dataset, GPFitConfig, PilcoConfig, PilcoLearner
    from hil.pilco._jax import jnp
    from hil.pilco.optimise import return_and_grad

    label, e, f, n, h, thresh, m = CASES[i]
    rng = np.random.default_rng(i)
    ds = Dataset(e, f)
    ds.add_transitions(*_synthetic(rng, e, f, n))
    cfg = PilcoConfig(
        state_dim=e,
        action_dim=f,
        horizon=h,
        u_max=np.ones(f),
        init_mean=np.zeros(e),
        init_cov=0.05 * np.eye(e),
        cost_target=np.zeros(e),
        cost_weights=np.eye(e),
        n_centres=N_CENTRES,
        gp=GPFitConfig(restarts=1, maxiter=100, sparse_threshold=thresh, n_inducing=max(m, 1)),
        policy_maxiter=maxiter,
        policy_time_budget=budget,
    )
    learner = PilcoLearner(cfg, ds)
    t0 = time.perf_counter()
    model = learner.fit_model()
    fit_s = time.perf_counter() - t0

    post = learner._posterior()
    flat = jnp.asarray(learner.policy.flatten(learner.params))
    kw = {"policy": learner.policy, "spec": learner.spec}
    t0 = time.perf_counter()
    v, g = return_and_grad(flat, post, learner.arrays, **kw)
    g.block_until_ready()
    compile_s = time.perf_counter() - t0
    times = []
    for k in range(3):
        t0 = time.perf_counter()
        v, g = return_and_grad(flat + 1e-3 * (k + 1), post, learner.arrays, **kw)
        g.block_until_ready()
        times.append(time.perf_counter() - t0)
    grad_s = float(np.median(times))

    t0 = time.perf_counter()
    res = learner.improve_policy()
    opt_s = time.perf_counter() - t0
    evals_per_iter = res.n_evals / max(maxiter, 1)
    return {
        "case": i,
        "label": label,
        "E": e,
        "F": f,
        "n": n,
        "H": h,
        "model": model.kind,
        "support": int(np.shape(post.support)[0]),
        "fit_s": fit_s,
        "compile_s": compile_s,
        "grad_s": grad_s,
        "opt_s": opt_s,
        "evals": res.n_evals,
        "iteration_s": fit_s + opt_s,
        "projected_100_s": fit_s + 100 * evals_per_iter * grad_s,
        "return_start": res.initial_value,
        "return_end": res.value,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", type=int, default=None)
    ap.add_argument("--maxiter", type=int, default=30)
    ap.add_argument("--budget", type=float, default=POLICY_TIME_BUDGET_S,
                    help="wall-clock cap of one policy optimisation, s (the campaigns' default; 0: none)")
    ap.add_argument("--json", action="store_true", help="print the raw figures as JSON (one case)")
    args = ap.parse_args()
    if args.case is not None and args.json:
        print(json.dumps(run_case(args.case, args.maxiter, args.budget or None)))
        return
    cases = range(len(CASES)) if args.case is None else [args.case]
    print(
        f"PILCO benchmark: {os.cpu_count()} CPUs, float64, RBF policy with {N_CENTRES} centres, "
        f"at most {args.maxiter} L-BFGS-B iterations and {args.budget:g} s per policy optimisation; "
        f"load avg {os.getloadavg()[0]:.1f}"
    )
    hdr = (
        f"{'case':<27}{'E':>2}{'F':>2}{'n':>6}{'H':>5} {'model':<10}{'fit s':>7}{'compile s':>10}"
        f"{'grad s':>8}{'iter s':>8}{'evals':>6}{'100-it s':>9}{'peak MB':>8}"
    )
    print(hdr)
    for i in cases:
        out = subprocess.run(
            [sys.executable, __file__, "--case", str(i), "--maxiter", str(args.maxiter), "--budget", str(args.budget), "--json"],
            capture_output=True,
            text=True,
        )
        if out.returncode != 0:
            print(f"case {i} failed:\n{out.stderr[-2000:]}")
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        model = f"{r['model']}({r['support']})"
        print(
            f"{r['label']:<27}{r['E']:>2}{r['F']:>2}{r['n']:>6}{r['H']:>5} {model:<10}{r['fit_s']:>7.1f}"
            f"{r['compile_s']:>10.1f}{r['grad_s']:>8.2f}{r['iteration_s']:>8.1f}{r['evals']:>6d}"
            f"{r['projected_100_s']:>9.0f}{r['peak_rss_mb']:>8.0f}",
            flush=True,
        )
    print(f"load avg at the end {os.getloadavg()[0]:.1f} (other processes share these cores)")


if __name__ == "__main__":
    main()
