"""What the swing-up examples share: an RK4 environment with noisy observations and the trial loop."""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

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


def main(doc: str, make_env: Callable[[int], RK4Env], make_config: Callable[[int, int], PilcoConfig],
         tip_distance: Callable[[np.ndarray], np.ndarray], success: Callable[[np.ndarray], bool], *,
         horizon: int, dt: float, trials: int = 15, maxiter: int = 150) -> None:
    """Parse ``--trials --seed --maxiter``, run PILCO and print one line per trial until success."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--trials", type=int, default=trials)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--maxiter", type=int, default=maxiter)
    args = ap.parse_args()
    t0 = time.perf_counter()

    def report(rec: TrialRecord) -> None:
        assert rec.states is not None
        d = tip_distance(rec.states)
        print(
            f"trial {rec.trial:2d}: data {rec.n_points:4d} ({rec.model_kind}), fit {rec.fit_seconds:5.1f} s, "
            f"opt {rec.opt.seconds:5.1f} s ({rec.opt.n_evals} evals), predicted cost {rec.opt.value:6.2f}, "
            f"actual {rec.episode_cost:6.2f}, final tip distance {d[-1]:.3f} m, "
            f"{'SUCCESS' if success(rec.states) else 'not yet'}  [{time.perf_counter() - t0:.0f} s]",
            flush=True,
        )

    learner = run_pilco(make_env(args.seed), make_config(args.seed, args.maxiter), args.trials, success=success,
                        callback=report)
    last = learner.history[-1]
    ok = last.states is not None and success(last.states)
    experience = (len(learner.history) + 1) * horizon * dt
    print(
        f"{'solved' if ok else 'NOT solved'} after {len(learner.history)} trials "
        f"({experience:.0f} s of experience incl. the random episode), {time.perf_counter() - t0:.0f} s wall"
    )
