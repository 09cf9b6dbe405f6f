"""One campaign of a sweep, as a Ray worker runs it: the same code path as ``hil campaign --yes``.

A job is a plain dict (it crosses process and machine boundaries): the scenario variant's TOML
text, an optional plant table's text, the seed and episodes, the run directory, and the sweep's
marker file. When the worker sees the marker, the run directory is on storage it shares with the
driver and the campaign runs in place; otherwise it runs in a local copy (unpacked from the
job's archive of what the driver already has) and returns the directory as a zip archive.
"""

from __future__ import annotations

import asyncio
import fcntl
import io
import json
import os
import socket
import sys
import tempfile
import time
import zipfile
from pathlib import Path
from typing import Any

from hil.pilco._malloc import allocator_env

WORKER_FILE = "sweep-worker.json"
"""In a run directory while a worker runs its campaign: host, pid and start time."""


def thread_env(cpus: int) -> dict[str, str]:
    """Environment that holds a campaign's BLAS and XLA threads to its ``cpus``, so that N campaigns
    on N cores do not fight over them."""
    n = str(max(1, cpus))
    env = {"OMP_NUM_THREADS": n, "OPENBLAS_NUM_THREADS": n, "MKL_NUM_THREADS": n}
    # hil.pilco's allocator settings, from the start: a Ray worker has threads (and their arenas)
    # before it imports JAX, and a late one-arena limit would not reach XLA's threads
    env |= allocator_env()
    # No XLA_FLAGS here: they are part of JAX's compilation-cache key, and a pinned worker's XLA
    # sizes its threads to its CPUs anyway, so it shares the compiled programs of `hil campaign`
    # (hold_to_cpus sets single-threaded XLA only for a worker it could not pin).
    return env


SINGLE_THREAD_XLA = "--xla_cpu_multi_thread_eigen=false"


CPU_LOCKS = Path(tempfile.gettempdir()) / "mullaya-hil-cpus"
"""One lock file per CPU of a node; a sweep worker holds the locks of the CPUs it is pinned to."""

_HELD: list[int] = []  # the lock files' descriptors, open for as long as this worker lives


def pin_to_free_cpus(cpus: int, lock_dir: Path = CPU_LOCKS) -> list[int]:
    """Pin this process to ``cpus`` of its CPUs that no other sweep worker on this node holds.

    Ray counts CPUs but does not assign particular ones. Unpinned, each campaign's XLA runtime
    sizes its thread pools to the whole machine, and N single-CPU campaigns on N cores then spend
    a quarter of their time in the kernel switching between each other's threads. The locks
    (``flock``, released by the kernel when the process ends) keep two workers off one CPU; a
    worker pinned once stays so. Returns the CPUs pinned to, or ``[]`` (left unpinned) where the
    platform cannot pin or too few are free.
    """
    if _HELD or not hasattr(os, "sched_setaffinity"):  # pinned already, or the platform cannot
        return sorted(os.sched_getaffinity(0)) if _HELD else []
    lock_dir.mkdir(parents=True, exist_ok=True)
    held: list[tuple[int, int]] = []
    for cpu in sorted(os.sched_getaffinity(0)):
        fd = os.open(lock_dir / f"cpu-{cpu}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue
        held.append((cpu, fd))
        if len(held) == cpus:
            break
    if len(held) < cpus:
        for _, fd in held:
            os.close(fd)
        return []
    _HELD.extend(fd for _, fd in held)
    os.sched_setaffinity(0, [cpu for cpu, _ in held])
    return [cpu for cpu, _ in held]


def hold_to_cpus(cpus: int, lock_dir: Path = CPU_LOCKS) -> list[int]:
    """:func:`pin_to_free_cpus`; a single-CPU worker left unpinned gets single-threaded XLA instead,
    if JAX has not started yet (its flags are read once). Returns the CPUs pinned to, or ``[]``."""
    pinned = pin_to_free_cpus(cpus, lock_dir)
    if not pinned and cpus <= 1 and "jax" not in sys.modules:
        os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} {SINGLE_THREAD_XLA}".strip()
    return pinned


def pack(run_dir: Path) -> bytes:
    """A run directory as zip bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(run_dir.rglob("*")):
            if path.is_file():
                zf.write(path, path.relative_to(run_dir))
    return buf.getvalue()


def unpack(archive: bytes, run_dir: Path) -> None:
    """What :func:`pack` made, into ``run_dir``."""
    run_dir.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(io.BytesIO(archive)) as zf:
        zf.extractall(run_dir)


def run_job(job: dict[str, Any]) -> dict[str, Any]:
    """Run (or resume) one campaign; ``{"summary": ..., "archive": bytes | None, "host": ...}``.

    A worker pins itself at its first job, before the campaign first imports JAX (whose thread
    pools are sized once, from the CPUs the process may use), and keeps those CPUs, and the
    programs JAX traced and compiled, for the campaigns it runs after.
    """
    hold_to_cpus(job.get("cpus", 1))
    shared = Path(job["marker"]).exists()
    if shared:
        return _run_in(Path(job["run_dir"]), job, shared=True)
    with tempfile.TemporaryDirectory(prefix="hil-sweep-") as tmp:
        local = Path(tmp) / Path(job["run_dir"]).name
        if job.get("archive"):
            unpack(job["archive"], local)
        return _run_in(local, job, shared=False)


def _run_in(run_dir: Path, job: dict[str, Any], *, shared: bool) -> dict[str, Any]:
    from hil.commands.campaign import finish_campaign, open_campaign
    from hil.learning.settings import CampaignSettings
    from hil.scenario import load_scenario

    run_dir.mkdir(parents=True, exist_ok=True)
    scenario_file = run_dir / "scenario.toml"
    scenario_file.write_text(job["scenario_toml"])
    plant = None
    if job.get("plant_toml") is not None:
        plant = run_dir / "plant.toml"
        plant.write_text(job["plant_toml"])
    (run_dir / WORKER_FILE).write_text(json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                                                   "started": time.time()}))
    try:
        scenario = load_scenario(scenario_file)
        settings = CampaignSettings(
            scenario=scenario.name, scenario_file=str(scenario_file.resolve()), seed=job["seed"], link="sil:",
            episodes=job["episodes"], random_episodes=job.get("random_episodes", 2), yes=True, plant=str(plant.resolve()) if plant else None,
            recipe=scenario.training.recipe,
        ).resolved()
        campaign = open_campaign(settings, run_dir)
        summary = asyncio.run(campaign.run())
        finish_campaign(campaign, summary)
    finally:
        (run_dir / WORKER_FILE).unlink(missing_ok=True)
    return {"summary": summary, "host": socket.gethostname(), "archive": None if shared else pack(run_dir)}
