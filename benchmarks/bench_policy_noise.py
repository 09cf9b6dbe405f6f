"""Learned policies against the PID on the same noise draws, with the scenario's sensor noise and without.

A campaign's best test is one noise draw, and so is its PID baseline; this flies each policy file and
the scenario's PID on the same test-course seeds, so that what a policy loses to the noise can be
told from what it loses without it. ``--scale`` re-flies a policy with some of its linear gains
scaled (the file re-hashed in a temporary directory), to see which way the flown metric moves:

    python benchmarks/bench_policy_noise.py --scenario depth --seeds 6 RUN/policies/policy-006.json
    python benchmarks/bench_policy_noise.py --scenario depth RUN/policies/policy-006.json \\
        --scale elevator_rad:q=1.3 --scale propeller_rpm:e_u=0.5

For a task with a held depth (depth, depth3) the table also gives the mean error of the held depth
and its standard deviation over the metric's window, from the dive's filtered state.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import tempfile
from pathlib import Path

import numpy as np

from hil.commands.compose import make_link
from hil.episode.session import run_dive
from hil.learning.controllers import PolicyController
from hil.learning.spec import learning_spec
from hil.navigation.ekf import NavNoise
from hil.pilco.policy_file import content_hash
from hil.safety.config import load_envelope, tightened_by
from hil.scenario import load_scenario
from hil.scenario.kinds.depth import DepthTask
from hil.scenario.types import Scenario

FIRST_SEED = 101
"""Test seeds from here on: a campaign's dives use seed * 1000 + index (+ 500 for its tests, 999 for
its PID baseline; ``hil.learning.campaign.dive_seed``), so no campaign of under 100 dives has flown
these draws."""


def scaled(policy: Path, scales: list[str], out_dir: Path) -> Path:
    """A copy of the linear policy file with ``ACTION:INPUT=FACTOR`` gains scaled, re-hashed."""
    doc = json.loads(policy.read_text())
    actions, state = doc["metadata"]["actions"], doc["metadata"]["state"]
    inputs = [state[i] for i in doc["policy_inputs"]]
    for item in scales:
        try:
            where, factor = item.split("=")
            action, name = where.split(":")
            doc["arrays"]["weights"][actions.index(action)][inputs.index(name)] *= float(factor)
        except (ValueError, KeyError) as exc:
            raise SystemExit(f"--scale {item}: expected ACTION:INPUT=FACTOR with an action of {actions} and an "
                             f"input of {inputs} of a linear policy ({exc})") from None
    doc["sha256"] = content_hash(doc)
    out = out_dir / f"{policy.stem}-scaled.json"
    out.write_text(json.dumps(doc))
    return out


def fly(sc: Scenario, policy: Path | None, seed: int, noise: float, log_dir: Path) -> dict:
    """One test dive of the PID (``policy`` None) or a policy file; its metric and held-depth figures."""
    env = tightened_by(load_envelope(), sc.envelope)
    ctrl = sc.make_controller("pid") if policy is None else PolicyController.from_file(policy, learning_spec(sc, env), "test")
    result = asyncio.run(run_dive(
        make_link("sil:", scenario=sc, seed=seed, noise=noise), ctrl, env, rate_hz=sc.control_rate_hz,
        duration_s=sc.duration_s("test"), log_path=log_dir / f"{seed}-{noise}.mcap",
        metadata={"scenario": sc.name, "seed": seed}, nav_noise=NavNoise.uniform(max(noise, 1e-4)),
        metrics=sc.metrics,
    ))  # fmt: skip
    out = {"metric": sc.metrics(result).get(sc.task.metric), "aborted": result.abort is not None}
    err = sc.task.held_depth_errors(sc, result) if isinstance(sc.task, DepthTask) else None
    if err is not None:
        out["mean"], out["sd"] = float(err.mean()), float(err.std())
    return out


def row(label: str, dives: list[dict]) -> str:
    """One table row: mean [min, max] of the metric, the held depth's mean error and sd, aborts."""
    m = [d["metric"] for d in dives if d["metric"] is not None]
    text = f"{np.mean(m):.4f} [{min(m):.4f}, {max(m):.4f}]" if m else "-"
    held = [d for d in dives if "mean" in d]
    extra = (f"  held depth: mean {np.mean([d['mean'] for d in held]):+.3f} m, sd {np.mean([d['sd'] for d in held]):.3f} m"
             if held else "")
    aborted = sum(d["aborted"] for d in dives)
    return f"  {label:<40} {text:>28}  per seed {' '.join('-' if v is None else f'{v:.3f}' for v in (d['metric'] for d in dives))}{extra}" + (
        f"  aborted {aborted}" if aborted else "")


def main() -> None:
    """Run and print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policies", nargs="*", type=Path, help="Policy files (hil campaign's policies/policy-NNN.json).")
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--scale", action="append", default=[], metavar="ACTION:INPUT=FACTOR",
                        help="Also fly each policy with this gain scaled (repeatable; all scalings together).")
    args = parser.parse_args()
    for p in args.policies:
        if not p.is_file():
            parser.error(f"no policy file {p}")
    sc = load_scenario(args.scenario)
    seeds = list(range(FIRST_SEED, FIRST_SEED + args.seeds))
    print(f"{args.scenario}: {sc.task.metric} over test seeds {seeds[0]}-{seeds[-1]}, mean [min, max]")
    with tempfile.TemporaryDirectory() as tmp:
        log_dir = Path(tmp)
        flown: list[tuple[str, Path | None]] = [("PID", None)]
        for p in args.policies:
            label = f"{p.resolve().parent.parent.name}/{p.stem}"  # RUN/policies/policy-NNN.json
            flown.append((label, p))
            if args.scale:
                flown.append((f"{label} {' '.join(args.scale)}", scaled(p, args.scale, log_dir)))
        for noise, what in ((sc.noise_variance, f"sensor noise {sc.noise_variance:g}"), (0.0, "no sensor noise")):
            print(what)
            for label, policy in flown:
                draws = seeds if noise > 0 else seeds[:3]  # without noise the seeds differ only in the start draw
                print(row(label, [fly(sc, policy, s, noise, log_dir) for s in draws]), flush=True)


if __name__ == "__main__":
    main()
