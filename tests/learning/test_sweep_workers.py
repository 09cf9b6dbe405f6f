"""Sweep workers: each pins itself to CPUs no other worker on its node holds, and a freed worker
gets another campaign of the variant it has compiled."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

from hil.commands.sweep import next_job
from hil.commands.sweep_job import pin_to_free_cpus

needs_affinity = pytest.mark.skipif(not hasattr(os, "sched_setaffinity"), reason="no CPU affinity on this platform")

HOLD = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from hil.commands.sweep_job import pin_to_free_cpus
    print(pin_to_free_cpus(int(sys.argv[2]), Path(sys.argv[1])), flush=True)
    time.sleep(60)
""")


def _holder(lock_dir, cpus: int) -> tuple[subprocess.Popen, list[int]]:
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(lock_dir), str(cpus)], stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline()
    return proc, json.loads(line)


@needs_affinity
def test_workers_take_different_cpus_and_a_dead_workers_cpu_is_free_again(tmp_path):
    mine = sorted(os.sched_getaffinity(0))
    if len(mine) < 2:
        pytest.skip("needs two CPUs")
    first, got_first = _holder(tmp_path, 1)
    try:
        second, got_second = _holder(tmp_path, 1)
        try:
            assert got_first == [mine[0]] and got_second == [mine[1]]
            with open(f"/proc/{second.pid}/status") as f:
                allowed = next(line for line in f if line.startswith("Cpus_allowed_list")).split()[1]
            assert allowed == str(mine[1])
        finally:
            second.kill()
            second.wait()
        third, got_third = _holder(tmp_path, 1)  # the kernel released the killed worker's lock
        third.kill()
        third.wait()
        assert got_third == [mine[1]]
    finally:
        first.kill()
        first.wait()


@needs_affinity
def test_too_few_free_cpus_leaves_the_worker_unpinned(tmp_path):
    mine = sorted(os.sched_getaffinity(0))
    holder, got = _holder(tmp_path, len(mine))
    try:
        assert got == mine
        before = os.sched_getaffinity(0)
        assert pin_to_free_cpus(1, tmp_path) == []
        assert os.sched_getaffinity(0) == before
    finally:
        holder.kill()
        holder.wait()


PIN_AND_SHOW_XLA = textwrap.dedent("""
    import json, os, sys
    from pathlib import Path
    from hil.commands.sweep_job import hold_to_cpus
    pinned = hold_to_cpus(1, Path(sys.argv[1]))
    print(json.dumps([pinned, os.environ.get("XLA_FLAGS", ""), "jax" in sys.modules]))
""")


@needs_affinity
def test_a_pinned_worker_keeps_the_plain_xla_flags_and_an_unpinned_one_goes_single_threaded(tmp_path):
    """XLA_FLAGS are part of JAX's compilation-cache key: a pinned worker must share hil campaign's."""
    def worker() -> tuple[list[int], str, bool]:
        env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
        out = subprocess.run([sys.executable, "-c", PIN_AND_SHOW_XLA, str(tmp_path)], env=env, capture_output=True,
                             text=True, check=True, timeout=60)
        return tuple(json.loads(out.stdout))

    pinned, flags, jax_started = worker()
    assert pinned and flags == "" and not jax_started
    holder, _ = _holder(tmp_path, len(os.sched_getaffinity(0)))  # every CPU taken
    try:
        pinned, flags, _ = worker()
        assert pinned == [] and flags == "--xla_cpu_multi_thread_eigen=false"
    finally:
        holder.kill()
        holder.wait()


def _jobs(spec: str) -> list[dict]:
    return [{"scenario_toml": name, "seed": i} for i, name in enumerate(spec)]


def test_the_first_jobs_spread_over_variants_and_a_freed_worker_keeps_its_variant():
    queue = _jobs("wwwdd")
    first = next_job(queue, None, [])
    second = next_job(queue, None, [first])
    assert (first["scenario_toml"], second["scenario_toml"]) == ("w", "d")
    assert next_job(queue, second, [first])["scenario_toml"] == "d"
    # no d left: the freed worker takes the variant with the most jobs left
    assert next_job(queue, second, [first])["scenario_toml"] == "w"
    assert [j["seed"] for j in queue] == [2]
