"""Close the loop between the baseline PID controllers and the SIL plant, and print what they do.

For each scenario (or one, with ``--scenario``): reset ``sim.plant.Plant`` at the scenario's start
state, then at the scenario's control rate take a sensor snapshot (noise variance from the
scenario), turn it into a :class:`~hil.navstate.NavState`, call the controller, apply the command
and advance the plant one control period. No episode manager, no envelope. Prints, per run:
arrival time (waypoint kinds: time at which the controller reports done, i.e. within the stop
radius of the last target), the times targets were switched, and for path tracking the RMSE of
the distance between the vehicle and the virtual point (the paper's metric: LOS-PID 1.214).

    python benchmarks/tune_pid.py [--scenario waypoint] [--kind pid] [--noise | --no-noise] [--seeds 3]

This is a measurement tool, not a test; ``docs/pid_tuning.md`` says how the gains were chosen.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from firmware_iface.messages import Telemetry
from hil.navstate import NavState
from hil.scenario import Scenario, load_scenario
from sim.errors import PlantDiverged
from sim.plant import Plant
from sim.sensors import SensorConfig


@dataclass
class RunResult:
    """Outcome of one closed-loop run (times in s, distances in m, angles in deg)."""

    scenario: str
    kind: str
    seed: int
    arrival_s: float | None
    switch_times_s: list[float]
    duration_s: float
    path_rmse_m: float | None
    depth_rmse_m: float | None
    depth_rmse_settled_m: float | None
    speed_rmse_settled_m_s: float | None
    fin_activity_deg: float
    max_depth_m: float
    max_abs_pitch_deg: float
    max_abs_roll_deg: float
    error: str | None = None


def nav_from_telemetry(tm: Telemetry, previous: NavState | None) -> NavState:
    """NavState from a snapshot; a field the snapshot lacks keeps its previous value (or 0)."""
    names = {
        "x": "north_m", "y": "east_m", "z": "depth_m", "phi": "roll_rad", "theta": "pitch_rad",
        "psi": "yaw_rad", "u": "u_m_s", "v": "v_m_s", "w": "w_m_s", "p": "p_rad_s", "q": "q_rad_s", "r": "r_rad_s",
    }  # fmt: skip
    values = {}
    for field, tm_name in names.items():
        value = getattr(tm, tm_name)
        values[field] = value if value is not None else (getattr(previous, field) if previous else 0.0)
    return NavState(**values)


def with_loops(scenario: Scenario, loops: Mapping[str, Mapping[str, float]]) -> Scenario:
    """A copy of ``scenario`` whose named loops have some gains replaced."""
    new = dict(scenario.controller.loops)
    for name, changes in loops.items():
        new[name] = dataclasses.replace(new[name], **changes)
    return dataclasses.replace(scenario, controller=dataclasses.replace(scenario.controller, loops=new))


SETTLE_S = 30.0
"""Depth errors before this time (the initial descent) are left out of the settled depth RMSE, s."""


def run(scenario: Scenario, kind: str = "pid", *, noise: bool = True, seed: int = 0,
        phase: str = "test", duration_s: float | None = None) -> RunResult:  # fmt: skip
    """One closed-loop run on the plant; see the module docstring."""
    sensors = SensorConfig.uniform(scenario.noise_variance) if noise else None
    plant = Plant(sensors=sensors, seed=seed)
    rng = np.random.default_rng(seed)
    eta = np.array(scenario.start.eta)
    if noise:  # the paper's start-position variance, kept in the water (z >= 0, NED)
        eta[:3] += rng.normal(0.0, math.sqrt(scenario.start.position_variance_m2), 3)
        eta[2] = max(eta[2], 0.0)
    plant.reset(eta=eta, nu=scenario.start.nu)
    ctl = scenario.make_controller(kind, phase)
    dt = scenario.dt_s
    if duration_s is None:
        duration_s = scenario.duration_s("test")
    n = round(duration_s / dt)
    nav: NavState | None = None
    switches, path_err, depth_err, speed_err, depth, pitch, roll, fins = [], [], [], [], [], [], [], []
    last_index, arrival, error = 0.0, None, None
    for k in range(n):
        t = k * dt
        tm = plant.measure()
        if tm is not None:
            nav = nav_from_telemetry(tm, nav)
        assert nav is not None
        cmd = ctl(t, nav)
        info = ctl.internals()
        truth = plant.state
        depth.append(truth.eta[2])
        pitch.append(abs(truth.eta[4]))
        roll.append(abs(truth.eta[3]))
        if "p_d.x" in info:
            p_d = np.array([info["p_d.x"], info["p_d.y"], info["p_d.z"]])
            path_err.append(float(np.linalg.norm(truth.eta[:3] - p_d)))
        if "z_d" in info:
            depth_err.append((t, info["z_d"] - truth.eta[2]))
        e_u = info.get("e_u", info.get("e_mu"))
        if e_u is not None and t >= SETTLE_S:
            speed_err.append(e_u)
        if info.get("target_index", 0.0) != last_index:
            last_index = info["target_index"]
            switches.append(t)
        if ctl.done:
            arrival = t
            break
        fins.append((cmd.rudder_rad, cmd.elevator_rad))
        plant.apply(cmd)
        try:
            plant.advance(dt)
        except PlantDiverged as exc:
            error = str(exc)
            break
    rms = lambda xs: float(np.sqrt(np.mean(np.square(xs)))) if len(xs) else None
    settled = [e for t_e, e in depth_err if t_e >= SETTLE_S]
    return RunResult(
        scenario.name, kind, seed, arrival, switches, (k + 1) * dt, rms(path_err),
        rms([e for _, e in depth_err]), rms(settled), rms(speed_err),
        math.degrees(float(np.sqrt(np.mean(np.square(np.diff(fins, axis=0)))))) if len(fins) > 1 else 0.0,
        float(max(depth)), math.degrees(max(pitch)), math.degrees(max(roll)), error,
    )  # fmt: skip


def _fmt(r: RunResult) -> str:
    arrival = f"{r.arrival_s:7.1f}" if r.arrival_s is not None else "   none"
    path = f"{r.path_rmse_m:6.3f}" if r.path_rmse_m is not None else "     -"
    dz = f"{r.depth_rmse_settled_m:6.3f}" if r.depth_rmse_settled_m is not None else "     -"
    sw = ",".join(f"{s:.1f}" for s in r.switch_times_s) or "-"
    return (f"{r.scenario:>9} {r.kind:>13} {r.seed:>4} {arrival} {sw:>14} {path} {dz} "
            f"{r.max_depth_m:6.2f} {r.max_abs_pitch_deg:6.1f} {r.max_abs_roll_deg:6.1f} {r.fin_activity_deg:6.2f} "
            f"{r.error or ''}")  # fmt: skip


HEADER = (f"{'scenario':>9} {'kind':>13} {'seed':>4} {'arrive':>7} {'switch at':>14} {'pRMSE':>6} {'zRMS30':>6} "
          f"{'maxz':>6} {'|th|':>6} {'|ph|':>6} {'dfin':>6}")  # fmt: skip


SEARCH: dict[str, list[tuple[str, float]]] = {
    # parameter -> value to try when it is 0 (multiplicative steps cannot leave 0)
    "pid": [
        ("feedforward.elevator_trim_rad_m2_s2", -0.15),
        ("loops.pitch.kp", 1.0), ("loops.pitch.kd", 0.5), ("loops.pitch.ki", 0.1),
        ("loops.heading.kp", 0.8), ("loops.heading.kd", 0.5), ("loops.heading.ki", 0.02),
        ("loops.speed.kp", 600.0), ("loops.speed.ki", 60.0),
    ],
    "depth": [("loops.depth.kp", 0.1), ("loops.depth.kd", 0.3), ("loops.depth.ki", 0.005)],
    "los-pid": [
        ("loops.elevation.kp", 3.5), ("loops.elevation.kd", 0.5), ("loops.elevation.ki", 0.3),
        ("loops.azimuth.kp", 0.4), ("loops.azimuth.kd", 0.3), ("loops.azimuth.ki", 0.05),
        ("loops.speed.kp", 1.9), ("loops.speed.ki", 0.1), ("feedforward.pitch_gain", 24.91),
    ],
}
FACTORS = (0.5, 0.7, 1.4, 2.0)


def with_params(scenario: Scenario, params: Mapping[str, float]) -> Scenario:
    """A copy with ``loops.<loop>.<gain>`` and ``feedforward.<term>`` values replaced."""
    loops: dict[str, dict[str, float]] = {}
    ff = dict(scenario.controller.feedforward)
    for key, value in params.items():
        parts = key.split(".")
        if parts[0] == "loops":
            loops.setdefault(parts[1], {})[parts[2]] = value
        else:
            ff[parts[1]] = value
    sc = with_loops(scenario, loops)
    return dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, feedforward=ff))


def objective(scenario: Scenario, kind: str, seeds: range) -> float:
    """Mean cost over noisy runs.

    Waypoint kinds: arrival time (s) + 100 s per m/s of settled surge RMSE (so that racing past
    the desired 1.2 m/s does not pay) + 100 s per metre of settled depth RMSE (depth kinds)
    + 10 s per degree of pitch beyond 30 deg + 2 s per degree of fin activity (RMS change of the
    fin commands per control step: noise-driven chatter). Path tracking: position RMSE (m)
    + 0.05 m per degree of fin activity. Failure: 1000.
    """
    costs = []
    for seed in seeds:
        r = run(scenario, kind, seed=seed)
        if r.error is not None:
            costs.append(1000.0)
        elif scenario.kind == "path":
            costs.append((r.path_rmse_m or 1000.0) + 0.05 * r.fin_activity_deg)
        else:
            cost = r.arrival_s if r.arrival_s is not None else 1000.0
            cost += 100.0 * (r.speed_rmse_settled_m_s or 0.0)
            if scenario.kind == "depth":
                cost += 100.0 * (r.depth_rmse_settled_m or 10.0)
            costs.append(cost + 10.0 * max(0.0, r.max_abs_pitch_deg - 30.0) + 2.0 * r.fin_activity_deg)
    return float(np.mean(costs))


def coordinate_search(scenario: Scenario, kind: str, names: list[tuple[str, float]], seeds: range,
                      passes: int = 2) -> tuple[dict[str, float], float]:  # fmt: skip
    """Multiplicative coordinate descent over ``names``; returns the best values and their cost."""
    current = {}
    for key, start in names:
        parts = key.split(".")
        if parts[0] == "loops":
            current[key] = getattr(scenario.controller.loops[parts[1]], parts[2])
        else:
            current[key] = scenario.controller.feedforward.get(parts[1], 0.0)
    best = objective(with_params(scenario, current), kind, seeds)
    print(f"  start cost {best:.3f}", flush=True)
    for _ in range(passes):
        for key, start in names:
            base = current[key]
            candidates = [base * f for f in FACTORS] if base != 0.0 else [start * f for f in (0.5, 1.0, 2.0)]
            for value in candidates:
                trial = {**current, key: value}
                try:
                    cost = objective(with_params(scenario, trial), kind, seeds)
                except ValueError:  # e.g. a gain pushed out of its valid range
                    continue
                if cost < best - 1e-9:
                    best, current = cost, trial
                    print(f"  {key} = {value:.5g}: cost {cost:.3f}", flush=True)
    return current, best


def search_main(names: list[str], seeds: int) -> None:
    """Tune each scenario's baseline on seeds 0..n-1, then report held-out seeds 100..104."""
    plan = {
        "waypoint": [("pid", SEARCH["pid"])],
        "depth": [("pid", SEARCH["pid"] + SEARCH["depth"])],
        "path": [("pid", SEARCH["los-pid"]), ("pid-autopilot", SEARCH["pid"])],
    }
    for name in names:
        sc = load_scenario(name)
        for kind, params in plan.get(name, []):
            params = [(k.replace("loops.speed", "loops.autopilot_speed") if kind == "pid-autopilot" else k, v)
                      for k, v in params]  # fmt: skip
            print(f"{name} / {kind}: searching {len(params)} parameters on {seeds} seeds", flush=True)
            values, cost = coordinate_search(sc, kind, params, range(seeds))
            held_out = objective(with_params(sc, values), kind, range(100, 105))
            print(f"{name} / {kind}: tuned cost {cost:.3f}, held-out seeds {held_out:.3f}")
            for key, value in values.items():
                print(f"    {key} = {value:.4g}")


def main() -> None:
    """Run every scenario and controller kind and print a table (or tune, with ``--search``)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", action="append", help="scenario name or TOML path (repeatable)")
    parser.add_argument("--kind", action="append", help="controller kind (repeatable; default: all for the scenario)")
    parser.add_argument("--noise", action=argparse.BooleanOptionalAction, default=True)
    parser.add_argument("--seeds", type=int, default=1, help="runs per scenario (seeds 0..n-1)")
    parser.add_argument("--search", action="store_true", help="tune the gains by coordinate descent")
    args = parser.parse_args()
    if args.search:
        search_main(args.scenario or ["waypoint", "depth", "path"], max(args.seeds, 3))
        return

    print(HEADER)
    start = time.perf_counter()
    for name in args.scenario or ["waypoint", "depth", "depth3", "path"]:
        sc = load_scenario(name)
        for kind in args.kind or sc.task.controllers:
            for seed in range(args.seeds):
                print(_fmt(run(sc, kind, noise=args.noise, seed=seed)), flush=True)
    print(f"wall time {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
