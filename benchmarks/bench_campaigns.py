"""The three learning campaigns over several seeds, side by side with PID and the paper (prints a table).

The campaigns are one ``hil sweep`` (Ray; each campaign ``hil campaign SCENARIO --seed N --yes`` on
the embedded SIL plant, in its own run directory under ``--out``; re-running resumes). This script
adds the bench's own columns and the depth3 test. Run:

    python benchmarks/bench_campaigns.py [--seeds 3] [--first-seed 0] [--episodes 10]
        [--scenarios waypoint depth path] [--out runs/bench] [--set KEY=VALUE ...] [--address RAY]

This is long: each training iteration takes up to a minute, so 3 scenarios x 3 seeds x 10 episodes
is of the order of an hour or more on 2 cores.

Under each scenario's row: trainings that failed outright (no policy for a numerical failure),
each seed's best test over its PID's, and for waypoint the physical minimum: the test course
straight from the start through the targets to the last stop radius, at the hull's top speed (the
SIL plant's steady surge at full propeller holding its depth), with each seed's best over it.
With ``--path-floor``, for path the start's floor (``bench_path_floor.py``, from the first 10 s)
from each seed's PID start and from its best completed test's start, beside 0.73 of its PID.

After the depth campaigns, the three-target test (``depth3``: a middle target at 3 m, the held
depth still 5 m) is flown by the PID and by each depth campaign's policy (its first success, else
its best completed test, else its best test) with ``hil dive``; the figures land in ``depth-sN/depth3.json``.
"""

from __future__ import annotations

import argparse
import functools
import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from firmware_iface.messages import ActuatorCommand
from hil.scenario import load_scenario
from sim.plant import Plant

@functools.cache
def top_speed_m_s() -> float:
    """The hull's top speed: steady surge at full propeller in straight flight at constant depth
    (the SIL plant, fins held by a pitch-and-depth loop; 300 s from 0.5 m/s)."""
    plant = Plant()
    plant.reset(eta=[0.0, 0.0, 10.0, 0.0, 0.0, 0.0], nu=[0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    depth_integral = 0.0
    for _ in range(3000):
        s = plant.state
        depth_integral += (s.eta[2] - 10.0) * 0.1
        # positive elevator pitches the nose down
        elevator = 1.0 * s.eta[4] + 0.5 * s.nu[4] - 0.3 * (s.eta[2] - 10.0) - 0.02 * depth_integral
        plant.apply(ActuatorCommand(plant.params["propeller.max_rpm"], 0.0, float(np.clip(elevator, -0.4, 0.4))))
        plant.advance(0.1)
    return float(plant.state.nu[0])


def physical_minimum_s(scenario: str, speed_m_s: float) -> float:
    """The waypoint test course flown straight from the start through each target to the stop
    radius of the last, at ``speed_m_s`` from the first instant: a lower bound on the arrival time."""
    sc = load_scenario(scenario)
    points = np.array([sc.start.eta[:3], *sc.targets("test")], dtype=float)
    length = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))) - sc.course.stop_radius_m
    return length / speed_m_s


def path_floors(rows: list[dict]) -> str:
    """Per path campaign: the start's floor (m) from its PID's start and from its best completed
    test's start (``bench_path_floor.py``, the first 10 s), and 0.73 of its PID's RMSE."""
    from bench_path_floor import Transient, best_test, dive_start  # a sibling script, imported only when asked for

    sc = load_scenario("path")
    cells = []
    for r in rows:
        seed = int(r["seed"])
        found = best_test(r["episodes"])
        starts = [(0, "pid")] + ([] if found is None else [(found[0], "test")])
        floors = [Transient(sc, *dive_start(sc, seed, i, phase), 10.0, 1.0).floor().course_floor_m
                  for i, phase in starts]
        test = "-" if found is None else f"{floors[1]:.2f}"
        cells.append(f"{floors[0]:.2f}/{test}/{0.73 * r['pid']['rmse_m']:.2f}")
    return f"start floor per seed, PID's start / best test's / 0.73 x PID (m): {', '.join(cells)}"


def failed_trainings(run: Path) -> int:
    """Trainings of one campaign that ended without a policy for a numerical failure (a refusal
    for the predicted breach is not one)."""
    trainings = json.loads((run / "campaign.json").read_text()).get("trainings", [])
    return sum(bool(t.get("failed")) for t in trainings)


def spread(values: list[float | None]) -> str:
    """median [min, max] (n) of the values that exist."""
    v = [x for x in values if x is not None]
    if not v:
        return "-"
    return f"{np.median(v):.3g} [{min(v):.3g}, {max(v):.3g}] (n={len(v)})"


def depth3(run: Path, summary: dict, seed: int) -> dict:
    """The three-target test of one depth campaign: the PID and the campaign's chosen policy on
    ``depth3`` (cached in ``run/depth3.json``)."""
    out = run / "depth3.json"
    if out.exists():
        return json.loads(out.read_text())
    files = {t["policy_hash"]: t["policy"] for t in json.loads((run / "campaign.json").read_text())["trainings"]
             if t.get("policy")}
    policies = [e for e in summary["episodes"] if e["controller"] == "policy" and e.get("policy_hash") in files]
    chosen = next((e for e in policies if e.get("success")), None) or min(
        (e for e in policies if not e.get("test_aborted") and e.get("depth_rmse_m") is not None),
        key=lambda e: e["depth_rmse_m"], default=None) or summary.get("pilco_best")
    policy = files.get(chosen["policy_hash"]) if chosen else None
    result: dict = {"policy": policy, "episode": chosen and chosen["index"]}
    for who, extra in (("pid", ["--controller", "pid"]),
                       ("pilco", ["--controller", "policy", "--policy", str(run / policy)] if policy else None)):
        if extra is None:
            result[who] = None
            continue
        proc = subprocess.run([sys.executable, "-m", "hil.cli", "dive", "--scenario", "depth3", *extra, "--seed",
                               str(seed * 1000 + 900), "--log-dir", str(run / "depth3")], capture_output=True, text=True)
        fields = dict(re.findall(r"^  (\w+): (.+)$", proc.stdout, re.M))
        outcome = re.search(r"^(\w+): .*\bticks\b", proc.stdout, re.M)
        result[who] = {"outcome": outcome.group(1) if outcome else f"failed: {proc.stderr.strip()[-200:]}",
                       **{k: _number(v) for k, v in fields.items()}}
    out.write_text(json.dumps(result, indent=1))
    return result


def _number(text: str) -> float | bool | str | None:
    """A metric value as printed by ``hil dive``."""
    if text in ("True", "False"):
        return text == "True"
    if text == "None":
        return None
    try:
        return float(text)
    except ValueError:
        return text


def main() -> None:
    """Run every campaign, then print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--scenarios", nargs="+", default=["waypoint", "depth", "path"])
    parser.add_argument("--out", type=Path, default=Path("runs/bench"))
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                        help="Passed on to hil sweep --set (a scenario key for every campaign).")
    parser.add_argument("--address", default=None, help="A Ray cluster to run on (hil sweep --address).")
    parser.add_argument("--path-floor", action="store_true",
                        help="For path, also the start's floor per seed (about a minute per start).")
    parser.add_argument("--report-only", action="store_true",
                        help="Run nothing: print the table from the run directories' summary.json files.")
    args = parser.parse_args()
    if not args.report_only:
        cmd = [sys.executable, "-m", "hil.cli", "sweep", *args.scenarios, "--seeds", str(args.seeds),
               "--first-seed", str(args.first_seed), "--episodes", str(args.episodes), "--out", str(args.out),
               *(x for kv in args.sets for x in ("--set", kv)), *(["--address", args.address] if args.address else [])]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd)
        print(f"hil sweep: exit {proc.returncode} after {time.perf_counter() - t0:.0f} s", flush=True)
    summaries: dict[str, list[dict]] = {}
    for name in args.scenarios:
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            run = args.out / f"{name}-s{seed}"
            if not (run / "summary.json").exists():
                print(f"{name} seed {seed}: no {run / 'summary.json'}", flush=True)
                continue
            summary = json.loads((run / "summary.json").read_text())
            if name == "depth":
                summary["_depth3"] = depth3(run, summary, seed)
            summaries.setdefault(name, []).append(summary)
    print()
    print(f"learning campaigns, {args.seeds} seeds, {args.episodes} learning dives each; median [min, max]")
    print(f"{'scenario':>9} {'metric':>15} {'PID':>28} {'PILCO best tested':>28} {'best completed test':>28} "
          f"{'first success':>22} {'train s/iter':>22}  paper PID / PILCO")
    for name, rows in summaries.items():
        # Each campaign's summary names its task metric and the paper's figures (the scenario's [paper]).
        metric, paper = rows[0]["metric"], rows[0].get("paper") or {}
        paper_pid, paper_pilco = paper.get("pid"), paper.get("pilco")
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
        failed = sum(failed_trainings(args.out / f"{name}-s{r['seed']}") for r in rows)
        print(f"{'':>9} {'':>15} successful campaigns: {successes}/{len(rows)}; policy tests completed: "
              f"{sum(not e.get('test_aborted') for e in tests)}/{len(tests)}; "
              f"aborted learning dives: {sum(e['aborted'] for r in rows for e in r['episodes'])}; "
              f"trainings failed outright: {failed}")
        ratios = [b / p if b is not None and p else None for b, p in zip(best, pid)]
        print(f"{'':>9} {'':>15} best / PID per seed: "
              f"{', '.join('-' if x is None else f'{x:.2f}' for x in ratios)}; below the PID on "
              f"{sum(x is not None and x < 1.0 for x in ratios)}/{len(rows)}; median {spread(ratios)}")
        if any((r.get("pid") or {}).get("cross_rmse_m") is not None for r in rows):  # path: where the error lies
            def parts(m: dict | None) -> str:
                vals = [(m or {}).get(f"{k}_rmse_m") for k in ("along", "cross", "vertical")]
                return "-" if None in vals else "/".join(f"{v:.2f}" for v in vals)
            print(f"{'':>9} {'':>15} along/cross/vertical RMSE per seed, PID: "
                  f"{', '.join(parts(r.get('pid')) for r in rows)}; PILCO best: "
                  f"{', '.join(parts(r.get('pilco_best')) for r in rows)}")
        if args.path_floor and name == "path":
            print(f"{'':>9} {'':>15} {path_floors(rows)}", flush=True)
        if metric == "arrival_time_s":
            floor = physical_minimum_s(name, top_speed_m_s())
            print(f"{'':>9} {'':>15} physical minimum {floor:.1f} s (the course straight, at the top speed "
                  f"{top_speed_m_s():.3f} m/s); best / minimum per seed: "
                  f"{', '.join('-' if b is None else f'{b / floor:.2f}' for b in best)}")
        three = [r["_depth3"] for r in rows if r.get("_depth3")]
        if three:
            pid3 = [(d.get("pid") or {}).get(metric) for d in three]
            pilco3 = [(d.get("pilco") or {}).get(metric) for d in three]
            reached = [bool((d.get("pilco") or {}).get("reached_all_targets")) for d in three]
            outcomes = [(d.get("pilco") or {}).get("outcome", "no policy") for d in three]
            print(f"{'depth3':>9} {metric:>15} {spread(pid3):>28} {spread(pilco3):>28}   three-target test of each "
                  f"campaign's policy: all targets reached {sum(reached)}/{len(three)}; outcomes {', '.join(outcomes)}")


if __name__ == "__main__":
    main()
