"""The navigation filter's error against the SIL plant's true state, per state, on the PID's dives.

The policy acts on the filter's output. Its error against the true state is not white: it lasts about
a second, and a controller follows it. This flies the scenario's PID on test-course seeds with the
scenario's sensor noise, reads the plant's true state at each control tick, and prints each state's
error: its sd, its autocorrelation, and the correlation time of an AR(1) fitted to that. The last
line is a scenario ``[policy] navigation_error`` table for the guidance errors whose error is one
state's (e_z from z, e_theta from theta, e_psi from psi, e_u from u; the guidance references move
with the position, which is slow):

    python benchmarks/bench_nav_error.py --scenario depth --seeds 4
"""

from __future__ import annotations

import argparse
import asyncio
import tempfile
from pathlib import Path

import numpy as np
from scipy.optimize import minimize_scalar

from firmware_iface.angles import wrap_angle
from hil.commands.compose import make_link
from hil.control.base import Controller, NavState
from hil.episode.session import run_dive
from hil.navigation.ekf import NavNoise
from hil.safety.config import load_envelope, tightened_by
from hil.scenario import load_scenario

FIRST_SEED = 101  # as bench_policy_noise: draws no campaign of under 100 dives has flown
FIELDS = ("z", "phi", "theta", "psi", "u", "w", "q", "r")
ERRORS = {"e_z": "z", "e_theta": "theta", "e_psi": "psi", "e_u": "u"}
"""Guidance errors whose navigation error is that of one state (up to its sign)."""
LAGS = 10
SETTLE_S = 20.0  # after the filter's start-up and the first approach, as the depth metric


class TruthProbe:
    """The PID, recording at each tick the filtered state and the plant's true state."""

    def __init__(self, inner: Controller, link: object) -> None:
        self.inner, self.link = inner, link
        self.rows: list[tuple[float, list[float], list[float]]] = []

    def reset(self) -> None:
        self.inner.reset()

    def __call__(self, t: float, state: NavState) -> object:
        true = self.link.plant.state  # type: ignore[attr-defined]
        eta, nu = true.eta, true.nu_r
        truth = dict(zip(("x", "y", "z", "phi", "theta", "psi"), eta)) | dict(zip(("u", "v", "w", "p", "q", "r"), nu))
        self.rows.append((t, [getattr(state, f) for f in FIELDS], [truth[f] for f in FIELDS]))
        return self.inner(t, state)

    def internals(self) -> dict[str, float]:
        return self.inner.internals()

    @property
    def done(self) -> bool:
        return self.inner.done


def correlation_time(acf: np.ndarray, dt: float) -> float:
    """tau of the AR(1) exp(-k dt / tau) closest to the autocorrelation at lags 1..len(acf)."""
    k = np.arange(1, len(acf) + 1)
    fit = minimize_scalar(lambda tau: np.sum((acf - np.exp(-k * dt / tau)) ** 2), bounds=(1e-3, 60.0), method="bounded")
    return float(fit.x)


def main() -> None:
    """Fly and print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="depth")
    parser.add_argument("--seeds", type=int, default=4)
    args = parser.parse_args()
    sc = load_scenario(args.scenario)
    env = tightened_by(load_envelope(), sc.envelope)
    dt = 1.0 / sc.control_rate_hz
    errors: list[np.ndarray] = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(FIRST_SEED, FIRST_SEED + args.seeds):
            link = make_link("sil:", scenario=sc, seed=seed, noise=sc.noise_variance)
            probe = TruthProbe(sc.make_controller("pid"), link)
            asyncio.run(run_dive(link, probe, env, rate_hz=sc.control_rate_hz, duration_s=sc.duration_s("test"),
                                 log_path=Path(tmp) / f"{seed}.mcap", metadata={"scenario": sc.name, "seed": seed},
                                 nav_noise=NavNoise.uniform(max(sc.noise_variance, 1e-4))))
            t = np.array([r[0] for r in probe.rows])
            e = np.array([r[1] for r in probe.rows]) - np.array([r[2] for r in probe.rows])
            for j in (FIELDS.index(f) for f in ("phi", "theta", "psi")):
                e[:, j] = wrap_angle(e[:, j])
            errors.append(e[t - t[0] > SETTLE_S])
    print(f"{args.scenario}: navigation filter minus the plant's truth, PID dives on seeds "
          f"{FIRST_SEED}-{FIRST_SEED + args.seeds - 1}, sensor noise {sc.noise_variance:g}, after {SETTLE_S:g} s")
    print(f"  {'state':>6} {'sd':>8} {'mean':>9} {'acf 1 tick':>11} {'acf 5 ticks':>12} {'AR(1) tau s':>12}")
    found: dict[str, tuple[float, float]] = {}
    for j, f in enumerate(FIELDS):
        sd = float(np.sqrt(np.mean(np.concatenate([e[:, j] - e[:, j].mean() for e in errors]) ** 2)))
        mean = float(np.mean(np.concatenate([e[:, j] for e in errors])))
        acf = np.mean([[np.corrcoef(e[:-k, j], e[k:, j])[0, 1] for k in range(1, LAGS + 1)] for e in errors], axis=0)
        tau = correlation_time(acf, dt)
        found[f] = (sd, tau)
        print(f"  {f:>6} {sd:8.4f} {mean:+9.4f} {acf[0]:11.2f} {acf[4]:12.2f} {tau:12.2f}")
    table = ", ".join(f"{name} = [{found[f][0]:.3f}, {found[f][1]:.1f}]" for name, f in ERRORS.items())
    print(f"  navigation_error = {{ {table} }}")


if __name__ == "__main__":
    main()
