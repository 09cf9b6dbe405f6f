"""A small real campaign on the embedded plant: explore, train, dive, test; then resume it."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

from click.testing import CliRunner

from hil.cli import main
from hil.logs import read_episode
from hil.pilco.policy_file import load_policy


def _short_waypoint(tmp_path: Path) -> Path:
    # The paper's waypoint task with a 4 s training window, so one training takes seconds.
    text = resources.files("hil.scenarios").joinpath("waypoint.toml").read_text()
    text = text.replace("duration_s = 12.0", "duration_s = 4.0")
    path = tmp_path / "waypoint-short.toml"
    path.write_text(text)
    return path


def _campaign(scenario: Path, run_dir: Path, episodes: int) -> str:
    result = CliRunner().invoke(main, ["campaign", str(scenario), "--run-dir", str(run_dir), "--episodes", str(episodes),
                                       "--random-episodes", "1", "--policy-iterations", "3", "--yes"])
    assert result.exit_code == 0, result.output
    return result.output


def test_campaign_runs_and_resumes(tmp_path: Path) -> None:
    scenario = _short_waypoint(tmp_path)
    run = tmp_path / "run"
    out = _campaign(scenario, run, 2)
    assert "PILCO" in out and "PID" in out
    summary = json.loads((run / "summary.json").read_text())
    assert summary["scenario"] == "waypoint" and summary["seed"] == 0
    assert [e["controller"] for e in summary["episodes"]] == ["random", "policy"]
    assert summary["pid"]["reached_all_targets"] is True and summary["pid"]["arrival_time_s"] > 100
    policy_row = summary["episodes"][1]
    for key in ("index", "controller", "cost", "arrival_time_s", "reached_all_targets", "aborted", "train_seconds",
                "predicted_cost", "breach_probability", "policy_hash"):
        assert key in policy_row, key
    assert policy_row["train_seconds"] > 0 and 0.0 <= policy_row["breach_probability"] <= 1.0
    assert "first_success_episode" in summary
    assert (run / "plots" / "cost.png").stat().st_size > 1000

    # The dive's log names the policy it flew, and that policy file is kept and verifies.
    log = read_episode(run / policy_row["log"])
    assert log.metadata["policy_hash"] == policy_row["policy_hash"]
    assert load_policy(run / "policies" / "policy-001.json").to_dict()["sha256"] == policy_row["policy_hash"]
    # The model learned from the random dive and from the start of the PID baseline's dive.
    report = json.loads((run / "reports" / "train-001.json").read_text())
    used = {line.split(":")[0]: line for line in report["episodes_used"]}
    assert set(used) == {"000-random.mcap", "pid.mcap"}, used
    assert used["pid.mcap"].startswith("pid.mcap: ") and "transitions" in used["pid.mcap"]
    assert report["n_transitions"] == 19 + 2 * 20, "a 4 s dive at 5 Hz, and two of its horizons of the PID dive"

    # Resume with a larger budget: the first two episodes stay as they were, one more is flown.
    _campaign(scenario, run, 3)
    again = json.loads((run / "summary.json").read_text())
    assert again["episodes"][:2] == summary["episodes"]
    assert len(again["episodes"]) == 3
    assert (run / "policies" / "policy-002.json").exists() or again["episodes"][2]["controller"] == "random"
    assert (run / "policies" / "policy-001.json").exists(), "every policy tried is kept"


def test_hil_train_reports_on_a_run(tmp_path: Path) -> None:
    scenario = _short_waypoint(tmp_path)
    run = tmp_path / "run"
    _campaign(scenario, run, 1)  # only the random episode
    result = CliRunner().invoke(main, ["train", str(run)])
    assert result.exit_code == 0, result.output
    assert "000-random.mcap: 19 transitions" in result.output
    assert "predicted cost" in result.output and "held-out SMSE" in result.output
    assert (run / "reports" / "train-001.json").exists()
