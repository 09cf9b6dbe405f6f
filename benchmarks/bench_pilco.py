"""Benchmark of the PILCO library at the MULLAYA scenario sizes (prints figures; not a test).

    python benchmarks/bench_pilco.py                 # all cases, each in its own process
    python benchmarks/bench_pilco.py --case 2        # one case
    python benchmarks/bench_pilco.py --maxiter 40    # policy-optimisation iterations per case
    python benchmarks/bench_pilco.py --budget 0      # no wall-clock cap on the optimisation
    python benchmarks/bench_pilco.py --compare 3deeb4f   # the same cases with that revision's library, side by side

For each case: time of the GP fit, compile time and median time of one gradient of the expected
return (value_and_grad through the lax.scan rollout), one training iteration (GP fit plus
at most ``--maxiter`` L-BFGS-B iterations within ``--budget`` seconds, the campaigns' cap; compile
excluded: it happens once per shape and process), "floor s": the moment-matching kernels' arithmetic
alone at the case's sizes (:func:`kernel_floor`, a lower bound of any exact gradient built of XLA's
ops here), the projection to 100 iterations without a cap,
and the peak resident memory of the process (each case runs in a fresh process). Data are synthetic
transitions of a smooth random nonlinear system (state 3-7, actions 3). Target: at most 60 s per
training iteration.

``--compare REV`` checks REV out into a temporary ``git worktree`` and runs this script's case I
again in a subprocess with that revision's library first on the path, right after this revision's
run of the case, so both see the same machine and load; the speed-up columns are old/new per
training iteration, in wall time and in CPU time of the process (steadier when other processes
share the cores), and "grad/flr" is the old gradient's time over this floor: the most any rewrite of
the code around the kernels could gain per gradient. After each case a fresh process
(``--probe I``) calls the compiled value-and-gradient once on the same shapes: "2nd s" is that
call's time (tracing and loading included) and "new" the number of programs it had to compile,
i.e. missed in the persistent compilation cache (0: it compiled nothing).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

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


def _config(i: int, maxiter: int, budget: float | None):  # noqa: ANN202 - PilcoConfig, imported lazily
    from hil.pilco import GPFitConfig, PilcoConfig

    label, e, f, n, h, thresh, m = CASES[i]
    return PilcoConfig(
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


def kernel_floor(pairs: int, n: int, d: int, h: int) -> float:
    """Median seconds of the moment-matching kernels' arithmetic alone at these sizes: per rollout
    step and output pair one ``exp`` of an n x n matrix and the two n x n x d contractions an exact
    value and gradient cannot do without (``Q = exp(qa + qb + za zb^T)``, then ``Q [b, b zb]`` and
    ``ba^T Q``), H steps in a ``lax.scan`` whose next step depends on the last. No Cholesky, policy,
    cost or backward bookkeeping: an exact value and gradient built of XLA's ops on this machine is
    not faster, so old grad s / floor s bounds what a rewrite of the rest can gain per gradient."""
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(0)
    za0, zb = (jnp.asarray(0.1 * rng.standard_normal((pairs, n, d))) for _ in range(2))
    qa, b = (jnp.asarray(0.1 * rng.standard_normal((pairs, n))) for _ in range(2))
    w = jnp.concatenate([b[:, :, None], b[:, :, None] * zb], -1)

    @jax.jit
    def run(za: jax.Array) -> jax.Array:
        def step(z: jax.Array, _: None) -> tuple[jax.Array, None]:
            q = jnp.exp(qa[:, :, None] + qa[:, None, :] + jnp.einsum("pid,pjd->pij", z, zb))
            right = jnp.einsum("pij,pjk->pik", q, w)
            left = jnp.einsum("pi,pij->pj", b, q)
            return z + 1e-9 * (right[..., 1:] + left[..., None]), None

        return jax.lax.scan(step, za, None, length=h)[0]

    run(za0).block_until_ready()
    times = []
    for k in range(5):
        t0 = time.perf_counter()
        run(za0 + 1e-6 * k).block_until_ready()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def run_case(i: int, maxiter: int, budget: float | None, floor: bool = True) -> dict:
    """Run one case in this process; returns the figures (``floor``: with :func:`kernel_floor`'s)."""
    import hil.pilco
    from hil.pilco import Dataset, PilcoLearner
    from hil.pilco._jax import jnp
    from hil.pilco.optimise import return_and_grad

    try:  # this revision's batched screening (absent from older revisions run by --compare)
        from hil.pilco.optimise import screen_returns
    except ImportError:
        screen_returns = None

    label, e, f, n, h, thresh, m = CASES[i]
    rng = np.random.default_rng(i)
    ds = Dataset(e, f)
    ds.add_transitions(*_synthetic(rng, e, f, n))
    learner = PilcoLearner(_config(i, maxiter, budget), ds)
    t0, c0 = time.perf_counter(), time.process_time()
    model = learner.fit_model()
    fit_s, fit_cpu = time.perf_counter() - t0, time.process_time() - c0

    post = learner._posterior()
    flat = jnp.asarray(learner.policy.flatten(learner.params))
    kw = {"policy": learner.policy, "spec": learner.spec}
    t0 = time.perf_counter()
    v, g = return_and_grad(flat, post, learner.arrays, **kw)
    g.block_until_ready()
    compile_s = time.perf_counter() - t0
    times, cpus = [], []
    for k in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        v, g = return_and_grad(flat + 1e-3 * (k + 1), post, learner.arrays, **kw)
        g.block_until_ready()
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    grad_s, grad_cpu = float(np.median(times)), float(np.median(cpus))
    # the restart screening's batched program, compiled (or loaded) outside the timed iteration as
    # the gradient's is
    k = learner.config.policy_restarts + 1
    if screen_returns is not None and k > 1:
        screen_returns(learner.policy, np.tile(np.asarray(flat), (k, 1)), post, learner.spec, learner.arrays)

    t0, c0 = time.perf_counter(), time.process_time()
    res = learner.improve_policy()
    opt_s, opt_cpu = time.perf_counter() - t0, time.process_time() - c0
    evals_per_iter = res.n_evals / max(maxiter, 1)
    support = int(np.shape(post.support)[0])
    return {
        "case": i,
        "library": str(Path(hil.pilco.__file__).parent),
        "label": label,
        "E": e,
        "F": f,
        "n": n,
        "H": h,
        "model": model.kind,
        "support": support,
        "fit_s": fit_s,
        "compile_s": compile_s,
        "grad_s": grad_s,
        "floor_s": kernel_floor(e * (e + 1) // 2, support, learner.spec.model_input_dim, h) if floor else None,
        "opt_s": opt_s,
        "evals": res.n_evals,
        "iteration_s": fit_s + opt_s,
        "iteration_cpu_s": fit_cpu + opt_cpu,
        "grad_cpu_s": grad_cpu,
        "projected_100_s": fit_s + 100 * evals_per_iter * grad_s,
        "return_start": res.initial_value,
        "return_end": res.value,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def probe(i: int, maxiter: int) -> dict:
    """A fresh process's first call of the value-and-gradient at case ``i``'s shapes (random model
    arrays: the compiled program depends on shapes only), and the cache entries it wrote."""
    from hil.pilco import Dataset, PilcoLearner
    from hil.pilco._jax import compilation_cache_dir, jnp
    from hil.pilco.optimise import return_and_grad
    from hil.pilco.posterior import GPPosterior

    label, e, f, n, h, thresh, m = CASES[i]
    cfg = _config(i, maxiter, None)
    learner = PilcoLearner(cfg, Dataset(e, f))
    support = m if n > thresh else max(cfg.capacity(), n)
    rng = np.random.default_rng(0)
    d = learner.spec.model_input_dim
    post = GPPosterior(rng.standard_normal((support, d)), 0.01 * rng.standard_normal((e, support)),
                       np.zeros((e, support, support)), np.ones((e, d)), np.ones(e))
    import jax.monitoring

    events: list[str] = []
    jax.monitoring.register_event_listener(lambda name, **_: events.append(name))
    t0 = time.perf_counter()
    v, g = return_and_grad(jnp.asarray(learner.policy.flatten(learner.params)), post, learner.arrays,
                           policy=learner.policy, spec=learner.spec)
    g.block_until_ready()
    first_s = time.perf_counter() - t0
    return {"case": i, "first_call_s": first_s, "cache_dir": str(compilation_cache_dir()),
            "cache_hits": events.count("/jax/compilation_cache/cache_hits"),
            "compiled": events.count("/jax/compilation_cache/cache_misses")}


def _run(cmd: list[str], cwd: Path, pythonpath: Path) -> dict | str:
    env = {**os.environ, "PYTHONPATH": str(pythonpath)}
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=cwd, env=env)
    if out.returncode != 0:
        return out.stderr[-2000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _old_tree(rev: str) -> Path:
    """A detached ``git worktree`` of ``rev`` in a temporary directory (removed by the caller)."""
    path = Path(tempfile.mkdtemp(prefix="bench-pilco-")) / "old"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(path), rev], check=True,
                   capture_output=True)
    return path


ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", type=int, default=None)
    ap.add_argument("--maxiter", type=int, default=30)
    ap.add_argument("--budget", type=float, default=None,
                    help="wall-clock cap of one policy optimisation, s (the campaigns' default; 0: none)")
    ap.add_argument("--json", action="store_true", help="print the raw figures as JSON (one case)")
    ap.add_argument("--probe", type=int, default=None, help=argparse.SUPPRESS)
    # the old revision's run: the floor is this harness's arithmetic, the same whatever the library
    ap.add_argument("--no-floor", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--compare", metavar="REV", default=None,
                    help="also run each case with the library of git revision REV (a temporary worktree)")
    args = ap.parse_args()
    if args.budget is None:
        # Imported here, not at the top: with --compare this harness also runs on an older library,
        # whose hil.learning may predate the module; the subprocesses are always given --budget.
        from hil.learning.settings import POLICY_TIME_BUDGET_S

        args.budget = POLICY_TIME_BUDGET_S
    if args.probe is not None:
        print(json.dumps(probe(args.probe, args.maxiter)))
        return
    if args.case is not None and args.json:
        print(json.dumps(run_case(args.case, args.maxiter, args.budget or None, floor=not args.no_floor)))
        return
    cases = range(len(CASES)) if args.case is None else [args.case]
    print(
        f"PILCO benchmark: {os.cpu_count()} CPUs, float64, RBF policy with {N_CENTRES} centres, "
        f"at most {args.maxiter} L-BFGS-B iterations and {args.budget:g} s per policy optimisation; "
        f"load avg {os.getloadavg()[0]:.1f}" + (f"; old = {args.compare}" if args.compare else "")
    )
    hdr = (
        f"{'case':<27}{'E':>2}{'F':>2}{'n':>6}{'H':>5} {'model':<10}{'fit s':>7}{'compile s':>10}"
        f"{'grad s':>8}{'floor s':>8}{'iter s':>8}{'evals':>6}{'100-it s':>9}{'peak MB':>8}{'2nd s':>7}{'new':>4}"
    )
    print(hdr + (f"{'old grad':>9}{'grad/flr':>9}{'old iter':>9}{'old ev':>7}{'speed-up':>9}{'cpu new':>8}{'cpu old':>8}{'cpu x':>6}"
                 if args.compare else ""))
    # a terminated run still removes its worktree (the finally below)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    old = _old_tree(args.compare) if args.compare else None
    base = [sys.executable, "benchmarks/bench_pilco.py", "--maxiter", str(args.maxiter), "--budget", str(args.budget)]
    try:
        for i in cases:
            r = _run([*base, "--case", str(i), "--json"], ROOT, ROOT)
            if isinstance(r, str):
                print(f"case {i} failed:\n{r}")
                continue
            p = _run([*base, "--probe", str(i)], ROOT, ROOT)
            second = (f"{p['first_call_s']:>7.2f}{p['compiled']:>4d}" if isinstance(p, dict)
                      else f"{'fail':>7}{'-':>4}")
            model = f"{r['model']}({r['support']})"
            line = (
                f"{r['label']:<27}{r['E']:>2}{r['F']:>2}{r['n']:>6}{r['H']:>5} {model:<10}{r['fit_s']:>7.1f}"
                f"{r['compile_s']:>10.1f}{r['grad_s']:>8.2f}{r['floor_s']:>8.3f}{r['iteration_s']:>8.1f}{r['evals']:>6d}"
                f"{r['projected_100_s']:>9.0f}{r['peak_rss_mb']:>8.0f}{second}"
            )
            if old is not None:
                # this harness, that revision's library (first on the path): the same measurement
                o = _run([sys.executable, str(ROOT / "benchmarks" / "bench_pilco.py"), *base[2:], "--case", str(i),
                          "--json", "--no-floor"], old, old)
                if isinstance(o, dict) and not o["library"].startswith(str(old)):
                    o = f"the old run imported {o['library']}, not the worktree"
                if isinstance(o, dict):
                    o_cpu = o["iteration_cpu_s"]
                    line += (f"{o['grad_s']:>9.2f}{o['grad_s'] / r['floor_s']:>8.1f}x{o['iteration_s']:>9.1f}{o['evals']:>7d}"
                             f"{o['iteration_s'] / r['iteration_s']:>8.1f}x{r['iteration_cpu_s']:>8.1f}{o_cpu:>8.1f}"
                             f"{o_cpu / r['iteration_cpu_s']:>5.1f}x")
                else:
                    line += "  old failed"
            print(line, flush=True)
    finally:
        if old is not None:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(old)], capture_output=True)
    print(f"load avg at the end {os.getloadavg()[0]:.1f} (other processes share these cores)")


if __name__ == "__main__":
    main()
