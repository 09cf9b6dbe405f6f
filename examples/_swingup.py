"""What the swing-up examples share: an RK4 environment with noisy observations and the trial loop."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.pilco import PilcoConfig, TrialRecord, run_pilco

Rhs = Callable[[np.ndarray, float], np.ndarray]


class RK4Env:
    """Environment for PILCO: RK4 with a zero-order-hold action over ``dt``, noisy observations.

    Args:
        rhs: time derivative of the state (units per s) under action u.
        dt: step, s.  u_max: action limit (clipped).  init_std: std of the initial state around 0.
        noise_std: observation noise std (the learner never sees the true state).
    """

    def __init__(self, rhs: Rhs, dim: int, *, dt: float, u_max: float, init_std: float, seed: int = 0,
                 noise_std: float = 0.01, substeps: int = 10) -> None:
        self.rhs, self.dt, self.u_max, self.init_std = rhs, dt, u_max, init_std
        self.rng = np.random.default_rng(seed)
        self.noise_std = noise_std
        self.substeps = substeps
        self.z = np.zeros(dim)

    def _observe(self) -> np.ndarray:
        return self.z + self.noise_std * self.rng.standard_normal(len(self.z))

    def reset(self) -> np.ndarray:
        """Start from N(0, init_std^2 I); returns the observed state."""
        self.z = self.init_std * self.rng.standard_normal(len(self.z))
        return self._observe()

    def step(self, action: np.ndarray) -> np.ndarray:
        """Apply the (clipped) action for dt; returns the observed state."""
        u = float(np.clip(action[0], -self.u_max, self.u_max))
        h = self.dt / self.substeps
        z = self.z
        for _ in range(self.substeps):
            k1 = self.rhs(z, u)
            k2 = self.rhs(z + 0.5 * h * k1, u)
            k3 = self.rhs(z + 0.5 * h * k2, u)
            k4 = self.rhs(z + h * k3, u)
            z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.z = z
        return self._observe()


@dataclass(frozen=True)
class SwingUp:
    """One swing-up problem: its environment, its PILCO settings and its success test.

    ``make_env(seed, init_std)``, ``make_config(seed, maxiter, init_std)``; ``tip_distance(states)``
    in m. Success: the tip stays within ``tolerance`` m of upright over the last ``hold`` steps.
    """

    name: str
    make_env: Callable[[int, float], RK4Env]
    make_config: Callable[[int, int, float], PilcoConfig]
    tip_distance: Callable[[np.ndarray], np.ndarray]
    horizon: int
    dt: float
    tolerance: float = 0.2
    hold: int = 10

    def success(self, states: np.ndarray) -> bool:
        """The tip within ``tolerance`` of upright over the last ``hold`` steps."""
        return bool(np.all(self.tip_distance(states[-self.hold:]) < self.tolerance))


def solve(problem: SwingUp, seed: int, *, trials: int = 15, maxiter: int = 150, init_std: float = 0.1,
          report: Callable[[TrialRecord, float], None] | None = None) -> dict[str, Any]:
    """Run PILCO (one random episode, then up to ``trials``) until an episode succeeds.

    Returns:
        solved, trials (PILCO episodes run), experience_s (random episode included), wall_s,
        final tip distance of the last episode, and the learner's numerics counts.
    """
    t0 = time.perf_counter()

    def callback(rec: TrialRecord) -> None:
        if report is not None:
            report(rec, time.perf_counter() - t0)

    learner = run_pilco(problem.make_env(seed, init_std), problem.make_config(seed, maxiter, init_std), trials,
                        success=problem.success, callback=callback)
    last = learner.history[-1]
    ok = last.states is not None and problem.success(last.states)
    return {
        "solved": ok,
        "trials": len(learner.history),
        "experience_s": (len(learner.history) + 1) * problem.horizon * problem.dt,
        "wall_s": time.perf_counter() - t0,
        "final_tip_m": float(problem.tip_distance(last.states)[-1]) if last.states is not None else float("nan"),
        "numerics": dict(learner.numerics),
    }


def main(doc: str, problems: dict[str, SwingUp], *, trials: int = 15, maxiter: int = 150) -> int:
    """Parse ``--trials --seed --maxiter --init-std --variant``, run PILCO, print one line per trial.

    Returns:
        The exit code: 0 if an episode succeeded, 1 if not.
    """
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--trials", type=int, default=trials)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--maxiter", type=int, default=maxiter)
    ap.add_argument("--init-std", type=float, default=0.1, help="std of the start distribution (each state)")
    ap.add_argument("--variant", choices=sorted(problems), default=next(iter(problems)),
                    help="physical constants (see the module's VARIANTS)")
    args = ap.parse_args()
    problem = problems[args.variant]

    def report(rec: TrialRecord, elapsed: float) -> None:
        assert rec.states is not None
        d = problem.tip_distance(rec.states)
        print(
            f"trial {rec.trial:2d}: data {rec.n_points:4d} ({rec.model_kind}), fit {rec.fit_seconds:5.1f} s, "
            f"opt {rec.opt.seconds:5.1f} s ({rec.opt.n_evals} evals, stages {rec.opt.stages}, start "
            f"{rec.opt.restart}), predicted cost {rec.opt.value:6.2f}, actual {rec.episode_cost:6.2f}, "
            f"final tip distance {d[-1]:.3f} m, {'SUCCESS' if problem.success(rec.states) else 'not yet'}  "
            f"[{elapsed:.0f} s]",
            flush=True,
        )

    out = solve(problem, args.seed, trials=args.trials, maxiter=args.maxiter, init_std=args.init_std, report=report)
    print(
        f"{'solved' if out['solved'] else 'NOT solved'} after {out['trials']} trials "
        f"({out['experience_s']:.0f} s of experience incl. the random episode), {out['wall_s']:.0f} s wall; "
        f"numerics {out['numerics']}"
    )
    return 0 if out["solved"] else 1
