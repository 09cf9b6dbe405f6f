"""How close to the path the start lets any controller fly: the path task's transient floor.

Every path dive starts about 3 m from the moving path point, 1 m above it and 45 deg off its
heading, at 0.5 m/s, where the fins have little authority. This finds the open-loop command
sequence (propeller, rudder, elevator; piecewise linear with a knot every ``--knot`` s) that keeps
the noise-free SIL plant closest to the path point over the first ``--horizon`` s, within the
envelope's pitch and roll limits, with scipy's L-BFGS-B from a few constant guesses. Whatever
follows, no controller's RMSE over the whole course can be lower than

    floor = sqrt(horizon / duration * mean squared error over the horizon)

if the optimum is the global one (a local optimiser gives an estimate from above of that floor,
hence the several starts and the finer knots of ``--knot 0.5``). With campaign run directories it
prints, per campaign, the floor for the start drawn for its PID baseline and for its best test,
and what the paper's ratio asks there:

    python benchmarks/bench_path_floor.py                       # the scenario's nominal start
    python benchmarks/bench_path_floor.py --seeds 0 1 2 3 4     # each campaign seed's PID start
    python benchmarks/bench_path_floor.py --seeds 3 --tests 10  # and its tests' starts, episodes 2-10
    python benchmarks/bench_path_floor.py RUN [RUN ...]         # e.g. runs/bench/path-s0
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import minimize

from firmware_iface.messages import ActuatorCommand
from hil.commands.compose import sample_start
from hil.learning.campaign import dive_seed
from hil.logs.reader import read_episode
from hil.scenario import load_scenario
from hil.scenario.types import Scenario
from sim.errors import SimError
from sim.plant import Plant

ACTIONS = ("propeller_rpm", "rudder_rad", "elevator_rad")
"""The commands, in ``ActuatorCommand``'s order (the scenario's ``[policy]`` ranges by name)."""
GUESSES = ((0.4, 1.0, -1.0), (0.0, 0.5, -1.0), (0.6, 0.0, -0.5))
"""Constant first guesses in ``ACTIONS`` order, each in -1..1 of its range: the rudder to port and
the elevator nose-up, as both controllers fly the start, at several thrusts (full thrust with the
fins hard over breaches the pitch limit at once, where the objective is flat)."""
BREACH_COST = 1e3
"""The objective of a sequence that leaves the envelope or the plant's model."""


@dataclass(frozen=True)
class Floor:
    """The best command sequence found from one start: the mean squared position error over the
    horizon (m^2), its along/cross/vertical RMSE (m), and the floor on the whole course's RMSE (m)."""

    mean_sq_m2: float
    parts_m: tuple[float, float, float]
    course_floor_m: float


class Transient:
    """The path task's first ``horizon_s`` from one start, flown open loop on the noise-free plant."""

    def __init__(self, sc: Scenario, eta: list[float], nu: list[float], horizon_s: float, knot_s: float) -> None:
        self.sc, self.eta, self.nu = sc, eta, nu
        self.dt = sc.dt_s
        self.n = int(round(horizon_s / self.dt))
        self.t = np.arange(self.n) * self.dt
        self.knots = np.arange(0.0, horizon_s + 1e-9, knot_s)
        order = [sc.policy.actions.index(name) for name in ACTIONS]
        lo, hi = np.array(sc.policy.action_min, float)[order], np.array(sc.policy.action_max, float)[order]
        self.mid, self.half = (hi + lo) / 2, (hi - lo) / 2
        self.max_roll, self.max_pitch = sc.envelope.max_roll_rad, sc.envelope.max_pitch_rad
        self.horizon_s, self.duration_s = horizon_s, sc.course.duration_s

    def errors(self, x: np.ndarray) -> np.ndarray | None:
        """(n, 3) along/cross/vertical errors of command knots ``x`` (``ACTIONS`` x knots, -1..1), None
        on a breach."""
        a = x.reshape(3, len(self.knots))
        u = self.mid[:, None] + self.half[:, None] * np.stack([np.interp(self.t, self.knots, row) for row in a])
        plant = Plant()
        plant.reset(eta=self.eta, nu=self.nu)
        positions = []
        try:
            for i in range(self.n):
                s = plant.state
                if abs(s.eta[3]) > self.max_roll or abs(s.eta[4]) > self.max_pitch:
                    return None
                positions.append(s.eta[:3])
                plant.apply(ActuatorCommand(*(float(v) for v in u[:, i])))
                plant.advance(self.dt)
        except SimError:
            return None
        return self.sc.course.track_errors(self.t, positions)

    def objective(self, x: np.ndarray) -> float:
        e = self.errors(x)
        return BREACH_COST if e is None else float(np.mean(np.sum(e**2, axis=1)))

    def floor(self) -> Floor:
        """The best of the optimisations from ``GUESSES``."""
        k = len(self.knots)
        best = None
        for guess in GUESSES:
            x0 = np.repeat(np.asarray(guess, float), k)
            r = minimize(self.objective, x0, method="L-BFGS-B", bounds=[(-1.0, 1.0)] * (3 * k),
                         options={"maxiter": 400, "eps": 1e-4})
            if best is None or r.fun < best.fun:
                best = r
        e = self.errors(best.x)
        mean_sq = float(best.fun)
        parts = tuple(float(v) for v in np.sqrt(np.mean(e**2, axis=0))) if e is not None else (math.nan,) * 3
        return Floor(mean_sq, parts, math.sqrt(mean_sq * self.horizon_s / self.duration_s))


def dive_start(sc: Scenario, campaign_seed: int, index: int, phase: str) -> tuple[list[float], list[float]]:
    """(eta, nu): the start drawn for a campaign's dive (``dive_seed``'s phases)."""
    return sample_start(sc, dive_seed(campaign_seed, index, phase))


def flown_mean_sq(sc: Scenario, log: Path, horizon_s: float) -> float:
    """A flown dive's mean squared error over its first ``horizon_s`` (the filtered position, as the metric)."""
    tf = read_episode(log).telemetry_filtered
    t = np.asarray(tf["t_s"], float)
    t = t - t[0]
    keep = t < horizon_s
    e = sc.course.track_errors(t[keep], np.stack([tf["x"], tf["y"], tf["z"]], axis=1)[keep])
    return float(np.mean(np.sum(e**2, axis=1)))


def best_test(episodes: list[dict]) -> tuple[int, dict] | None:
    """(index, record) of a campaign's completed policy test with the lowest RMSE, from its
    episode records (``campaign.json`` or ``summary.json``); None: no test completed."""
    done = [e for e in episodes if e.get("controller") == "policy" and e.get("rmse_m") is not None
            and not e.get("test_aborted")]
    if not done:
        return None
    best = min(done, key=lambda e: e["rmse_m"])
    return int(best["index"]), best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="*", type=Path, help="path campaign run directories")
    parser.add_argument("--scenario", default="path")
    parser.add_argument("--horizon", type=float, default=20.0, help="the transient's length, s")
    parser.add_argument("--knot", type=float, default=1.0, help="command knot spacing, s")
    parser.add_argument("--seeds", nargs="*", type=int, default=[],
                        help="campaign seeds: the floor from the start drawn for each one's PID baseline")
    parser.add_argument("--tests", type=int, default=0, metavar="N",
                        help="with --seeds, also the starts drawn for the tests of episodes 2..N")
    parser.add_argument("--ratio", type=float, default=0.73, help="the target RMSE / PID")
    args = parser.parse_args()
    sc = load_scenario(args.scenario)

    def report(label: str, eta: list[float], nu: list[float], extra: str = "") -> Floor:
        t0 = time.perf_counter()
        f = Transient(sc, eta, nu, args.horizon, args.knot).floor()
        print(f"{label:>24}: start {np.round(eta[:3], 2)}; first {args.horizon:g} s mean sq {f.mean_sq_m2:.3f} m^2, "
              f"along/cross/vertical {np.round(f.parts_m, 2)}; course floor {f.course_floor_m:.3f} m{extra} "
              f"({time.perf_counter() - t0:.0f} s)", flush=True)
        return f

    if not args.runs and not args.seeds:
        report("nominal start", list(sc.start.eta), list(sc.start.nu))
    for seed in args.seeds:
        report(f"seed {seed} PID start", *dive_start(sc, seed, 0, "pid"))
        for index in range(2, args.tests + 1):
            report(f"seed {seed} test {index} start", *dive_start(sc, seed, index, "test"))
    for run in args.runs:
        data = json.loads((run / "campaign.json").read_text())
        seed = int(data["settings"]["seed"])
        pid = float(data["pid"]["rmse_m"])
        found = best_test(data["episodes"])
        pid_sq = flown_mean_sq(sc, run / "tests" / "pid.mcap", args.horizon)
        f_pid = report(f"{run.name} PID start", *dive_start(sc, seed, 0, "pid"),
                       f"; PID {pid:.3f} m, its first {args.horizon:g} s {pid_sq:.3f} m^2")
        if found is None:
            print(f"{'':>24}  no completed test; floor / PID {f_pid.course_floor_m / pid:.2f} (PID start)", flush=True)
            continue
        index, test = found
        test_sq = flown_mean_sq(sc, run / test["test_log"], args.horizon)
        f_test = report(f"{run.name} best test start", *dive_start(sc, seed, index, "test"),
                        f"; test {index}: {test['rmse_m']:.3f} m, its first {args.horizon:g} s {test_sq:.3f} m^2")
        print(f"{'':>24}  floor / PID: {f_pid.course_floor_m / pid:.2f} (PID start), {f_test.course_floor_m / pid:.2f} "
              f"(best test start); ratio {args.ratio} asks {args.ratio * pid:.3f} m", flush=True)


if __name__ == "__main__":
    main()
