"""``hil sweep``: many campaigns (scenarios x seeds x one grid of values) as Ray tasks, resumable.

Each campaign is ``hil campaign --yes`` on the embedded SIL plant (``hil.commands.sweep_job``), a
Ray task declaring its CPUs, with its BLAS and XLA threads held to them. Without ``--address`` Ray
starts on this machine with its cores; with one, the sweep joins that cluster. docs/sweeps.md.
"""

from __future__ import annotations

import json
import os
import secrets
import time
from collections import Counter
from pathlib import Path
from typing import Any

import click
from rich.console import Console
from rich.live import Live
from rich.table import Table

from hil.commands.overrides import Override, apply, parse_grid, parse_override, plant_of
from hil.commands.sweep_job import WORKER_FILE, pack, run_job, thread_env, unpack
from hil.commands.sweep_report import campaign_row, fmt, group_rows, write
from hil.commands.tables import WIDE, console_is_terminal
from hil.errors import ConfigError, HilError
from hil.scenario import scenario_data


class SweepFailed(HilError):
    """Some campaigns of a sweep failed (after Ray's retries); the others' results are written."""


def plan(scenarios: tuple[str, ...], seeds: range, episodes: int, out: Path, sets: list[Override],
         grid: list[Override]) -> list[dict[str, Any]]:
    """Every campaign of the sweep as a job (``hil.commands.sweep_job``), in a stable order.

    Raises:
        OverrideError, ScenarioError: an override or a variant that is not a valid scenario.
        OSError: an unreadable scenario or plant file.
    """
    import tomli_w

    jobs = []
    for scenario in scenarios:
        base, _ = scenario_data(scenario)
        stem = Path(scenario).stem
        for value in grid or [None]:
            overrides = sets + ([value] if value is not None else [])
            data = apply(base, overrides, scenario)
            plant = plant_of(overrides)
            label = value.label if value is not None else ""
            for seed in seeds:
                run_dir = out / f"{stem}{'-' + label if label else ''}-s{seed}"
                jobs.append({"scenario": stem, "grid_label": label, "seed": seed, "episodes": episodes,
                             "run_dir": str(run_dir.resolve()), "scenario_toml": tomli_w.dumps(data),
                             "plant_toml": Path(plant).read_text() if plant else None})
    return jobs


def finished(job: dict[str, Any]) -> dict[str, Any] | None:
    """The campaign's summary when it already flew all its dives, else None."""
    path = Path(job["run_dir"]) / "summary.json"
    if not path.exists():
        return None
    summary = json.loads(path.read_text())
    return summary if len(summary["episodes"]) >= job["episodes"] else None


@click.command("sweep")
@click.argument("scenarios", nargs=-1, required=True, metavar="SCENARIO...")
@click.option("--seeds", type=click.IntRange(min=1), default=3, show_default=True, help="Seeds per scenario and grid value.")
@click.option("--first-seed", type=int, default=0, show_default=True)
@click.option("--episodes", type=click.IntRange(min=0), default=10, show_default=True, help="Learning dives per campaign.")
@click.option("--random-episodes", type=click.IntRange(min=0), default=2, show_default=True,
              help="Exploration dives before each campaign's first training.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="Folder of the run directories and the sweep's results (re-running resumes).")
@click.option("--set", "sets", multiple=True, metavar="KEY=VALUE",
              help="Override one scenario key for all (training.duration_s=4, policy.inducing_points=50), or "
                   "plant=FILE (a plant parameter table: a vehicle variant). Repeatable.")
@click.option("--grid", default=None, metavar="KEY=V1,V2,...", help="Sweep one key over these values.")
@click.option("--address", default=None, help="A running Ray cluster to join (ray start --head); default: a local Ray.")
@click.option("--cpus-per-campaign", type=click.IntRange(min=1), default=1, show_default=True)
@click.option("--retries", type=click.IntRange(min=0), default=3, show_default=True,
              help="Times a campaign whose worker died is started again (it resumes from its run directory).")
def sweep_command(scenarios: tuple[str, ...], seeds: int, first_seed: int, episodes: int, random_episodes: int, out: Path,
                  sets: tuple[str, ...], grid: str | None, address: str | None, cpus_per_campaign: int,
                  retries: int) -> None:
    """Run SCENARIO... x seeds x the grid's values as learning campaigns on Ray, then compare them."""
    try:
        import ray
    except ImportError:
        raise ConfigError("hil sweep needs Ray: pip install 'mullaya-hil[sweep]'") from None
    out.mkdir(parents=True, exist_ok=True)
    jobs = [{**job, "random_episodes": random_episodes} for job in
            plan(scenarios, range(first_seed, first_seed + seeds), episodes, out,
                 [parse_override(s) for s in sets], parse_grid(grid) if grid else [])]
    marker = out / f".sweep-{secrets.token_hex(8)}"
    marker.write_text("the run directories here are shared with the workers\n")
    console = Console(width=None if console_is_terminal() else WIDE)
    results: dict[str, tuple[dict[str, Any] | None, str]] = {}
    todo = []
    for job in jobs:
        summary = finished(job)
        if summary is not None:
            results[job["run_dir"]] = (summary, "done")
        else:
            todo.append({**job, "marker": str(marker.resolve())})
    start = time.monotonic()
    try:
        if todo:
            ray.init(address=address, num_cpus=None if address else os.cpu_count(), include_dashboard=False,
                     log_to_driver=False, ignore_reinit_error=True)
            _run_all(ray, todo, results, cpus_per_campaign, retries, console, start)
    finally:
        marker.unlink(missing_ok=True)
        if todo:
            ray.shutdown()
    rows = [campaign_row(job, *results[job["run_dir"]]) for job in jobs]
    groups = group_rows(rows)
    files = write(out, rows, groups, {"scenarios": list(scenarios), "seeds": seeds, "first_seed": first_seed,
                                      "episodes": episodes, "random_episodes": random_episodes, "set": list(sets), "grid": grid,
                                      "wall_s": time.monotonic() - start})
    console.print(_table(groups))
    console.print(f"results: {', '.join(str(f) for f in files)}")
    failed = [r for r in rows if r["status"] != "done"]
    if failed:
        raise SweepFailed(f"{len(failed)} of {len(rows)} campaigns failed: "
                          + "; ".join(f"{r['run_dir']}: {r['status']}" for r in failed[:3]))


def next_job(queue: list[dict[str, Any]], after: dict[str, Any] | None, running: list[dict[str, Any]]) -> dict[str, Any]:
    """Take from ``queue`` the job a free worker should run next.

    A worker keeps its traced and compiled programs from one campaign to the next, and campaigns of
    one scenario variant (same TOML) reuse them: the worker that just ran ``after`` gets another of
    its variant when there is one; otherwise the variant with the most jobs left that no running
    worker is on (so that each variant is traced by as few workers as possible).
    """
    if after is not None:
        for i, job in enumerate(queue):
            if job["scenario_toml"] == after["scenario_toml"]:
                return queue.pop(i)
    busy = {job["scenario_toml"] for job in running}
    left = Counter(job["scenario_toml"] for job in queue)
    best = max(left, key=lambda key: (key not in busy, left[key]))
    return queue.pop(next(i for i, job in enumerate(queue) if job["scenario_toml"] == best))


def _run_all(ray: Any, todo: list[dict[str, Any]], results: dict[str, tuple[dict[str, Any] | None, str]],
             cpus: int, retries: int, console: Console, start: float) -> None:
    """Run the jobs with one in flight per free slot of the cluster, and show the progress."""
    task = ray.remote(num_cpus=cpus, max_retries=retries, runtime_env={"env_vars": thread_env(cpus)})(run_job)
    for job in todo:  # a non-shared worker resumes from what the driver has
        run_dir = Path(job["run_dir"])
        if run_dir.exists() and any(run_dir.iterdir()):
            job["archive"] = pack(run_dir)
    # Submitting one job per free slot, not all at once, lets the driver choose what a freed worker
    # runs next (next_job); Ray hands a new task to the idle worker.
    slots = max(1, int(ray.cluster_resources().get("CPU", 1)) // cpus)
    queue = list(todo)
    pending: dict[Any, dict[str, Any]] = {}

    def submit(after: dict[str, Any] | None) -> None:
        job = next_job(queue, after, list(pending.values()))
        pending[task.remote({**job, "cpus": cpus})] = job

    while queue and len(pending) < slots:
        submit(None)
    total, failed = len(todo), 0
    with Live(console=console, transient=False, auto_refresh=False) as live:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
            for ref in ready:
                job = pending.pop(ref)
                if queue:
                    submit(job)
                try:
                    result = ray.get(ref)
                except Exception as exc:  # a campaign's own error, or its worker died past the retries
                    failed += 1
                    results[job["run_dir"]] = (None, f"failed: {type(exc).__name__}: {str(exc).splitlines()[-1][:200]}")
                    continue
                if result["archive"] is not None:
                    unpack(result["archive"], Path(job["run_dir"]))
                results[job["run_dir"]] = (result["summary"], "done")
            done = total - len(pending) - len(queue) - failed
            running = sum((Path(j["run_dir"]) / WORKER_FILE).exists() for j in pending.values())
            elapsed = time.monotonic() - start
            waiting = len(queue) + len(pending) - running
            eta = f"{elapsed / (done + failed) * (len(pending) + len(queue)):.0f} s" if done + failed else "-"
            live.update(f"campaigns: {done} done, {running} running, {failed} failed, "
                        f"{waiting} waiting of {total}; elapsed {elapsed:.0f} s, ETA {eta}", refresh=True)


def _table(groups: list[dict[str, Any]]) -> Table:
    t = Table(title="sweep: median [min, max] over seeds")
    for col in ("scenario", "grid", "metric", "PID", "PILCO best tested", "successful", "first success",
                "train s/iter", "paper PID / PILCO"):
        t.add_column(col, justify="right")
    for g in groups:
        t.add_row(g["scenario"], g["grid"] or "-", g["metric"] or "-", fmt(g["pid"]), fmt(g["pilco_best"]),
                  f"{g['successful']}/{g['done']}", fmt(g["first_success_episode"]), fmt(g["train_s_per_iteration"]),
                  f"{g['paper_pid']} / {g['paper_pilco']}")
    return t
