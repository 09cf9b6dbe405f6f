"""``hil sweep`` on a real local Ray: 2 scenarios x 2 seeds, one worker killed mid-campaign."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hil.commands.overrides import OverrideError, apply, parse_grid, parse_override
from hil.scenario import ScenarioError, scenario_data

pytest.importorskip("ray")


def _wait(condition, timeout: float, what: str):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError(f"no {what} within {timeout} s")


def test_a_sweep_survives_a_killed_worker_and_agrees_with_its_campaigns(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "hil.cli", "sweep", "waypoint", "depth", "--seeds", "2", "--episodes", "2",
           "--set", "training.duration_s=4", "--out", str(out), "--retries", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "RAY_DEDUP_LOGS": "0"})
    try:
        def one_dive_in() -> Path | None:
            for worker in out.glob("*/sweep-worker.json"):
                state = worker.parent / "campaign.json"
                if state.exists() and json.loads(state.read_text())["episodes"]:
                    return worker
            return None

        worker = _wait(one_dive_in, 240.0, "campaign with a dive flown")
        run_dir = worker.parent
        first_log = run_dir / json.loads((run_dir / "campaign.json").read_text())["episodes"][0]["log"]
        kept = first_log.stat().st_mtime_ns
        os.kill(json.loads(worker.read_text())["pid"], signal.SIGKILL)
        output, _ = proc.communicate(timeout=400)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, output[-3000:]
    sweep = json.loads((out / "sweep.json").read_text())
    assert len(sweep["campaigns"]) == 4 and {c["status"] for c in sweep["campaigns"]} == {"done"}
    for c in sweep["campaigns"]:
        summary = json.loads((Path(c["run_dir"]) / "summary.json").read_text())
        assert (summary["scenario"], summary["seed"]) == (c["scenario"], c["seed"])
        assert c["pid"] == summary["pid"][summary["metric"]] and c["metric"] == summary["metric"]
        assert len(summary["episodes"]) == 2
    # The killed campaign was retried and resumed: the dive it had flown was kept, not flown again.
    assert first_log.stat().st_mtime_ns == kept
    assert [g["done"] for g in sweep["groups"]] == [2, 2]
    assert (out / "sweep.csv").read_text().count("\n") == 5 and (out / "sweep-depth.png").stat().st_size > 1000
    # Re-running the same command skips every finished campaign and starts no Ray.
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and "Started a local Ray" not in again.stdout + again.stderr
    assert json.loads((out / "sweep.json").read_text())["campaigns"] == sweep["campaigns"]


def test_overrides_and_grids_are_checked_before_anything_runs() -> None:
    assert parse_override("training.duration_s=4").value == 4
    assert [o.value for o in parse_grid("training.limit_penalty=1,3.5,x")] == [1, 3.5, "x"]
    text, _ = scenario_data("waypoint")
    data = apply(text, [parse_override("policy.inducing_points=50")], "waypoint")
    assert data["policy"]["inducing_points"] == 50
    with pytest.raises(ScenarioError, match="unknown key"):
        apply(text, [parse_override("training.no_such_knob=1")], "waypoint")
    with pytest.raises(OverrideError, match="KEY=VALUE"):
        parse_override("duration")
