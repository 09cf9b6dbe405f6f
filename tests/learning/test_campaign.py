"""A small real campaign on the embedded plant: explore, train, dive, test; then resume it."""

from __future__ import annotations

import json
import re
from importlib import resources
from pathlib import Path

from click.testing import CliRunner

from hil.cli import main
from hil.learning.campaign import dive_seed
from hil.scenario import Recipe, load_scenario
from hil.logs import read_episode
from hil.pilco.policy_file import load_policy


def _short_waypoint(tmp_path: Path) -> Path:
    # The paper's waypoint task with a 4 s training window, so one training takes seconds, and the
    # paper's random exploration and PILCO's warm start from the last policy (the shipped recipe
    # has its own test below).
    text = resources.files("hil.scenarios").joinpath("waypoint.toml").read_text()
    assert 'exploration = "pid"' in text and 'warm_start = "best"' in text
    text = (text.replace("duration_s = 12.0", "duration_s = 4.0").replace('exploration = "pid"', 'exploration = "random"')
            .replace('warm_start = "best"', 'warm_start = "last"'))
    path = tmp_path / "waypoint-short.toml"
    path.write_text(text)
    return path


def _campaign(scenario: Path, run_dir: Path, episodes: int, *more: str) -> str:
    result = CliRunner().invoke(main, ["campaign", str(scenario), "--run-dir", str(run_dir), "--episodes", str(episodes),
                                       "--random-episodes", "1", "--policy-iterations", "3", "--yes", *more])
    assert result.exit_code == 0, result.output
    return result.output


def test_campaign_runs_and_resumes(tmp_path: Path) -> None:
    scenario = _short_waypoint(tmp_path)
    run = tmp_path / "run"
    out = _campaign(scenario, run, 2)
    assert "PILCO" in out and "PID" in out
    assert "\u2026" not in out, "off a terminal no table cell is cut"
    assert "policy" in out and "random" in out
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
    settings = json.loads((run / "campaign.json").read_text())["settings"]
    assert settings["recipe"]["policy_seconds"] == 0.0, "on the embedded plant the optimiser is bounded by iterations only"
    assert (run / "plots" / "cost.png").stat().st_size > 1000

    # The dive's log names the policy it flew, and that policy file is kept and verifies.
    log = read_episode(run / policy_row["log"])
    assert log.metadata["policy_hash"] == policy_row["policy_hash"]
    assert load_policy(run / "policies" / "policy-001.json").to_dict()["sha256"] == policy_row["policy_hash"]
    # Each dive's SIL draw (noise, start) follows the campaign's seed scheme, which benchmarks redraw.
    assert log.metadata["seed"] == dive_seed(0, 1)
    assert read_episode(run / "tests" / "001-policy.mcap").metadata["seed"] == dive_seed(0, 1, "test")
    assert read_episode(run / "tests" / "pid.mcap").metadata["seed"] == dive_seed(0, 0, "pid")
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
    # The second training predicts policy 1's dive without that dive's transitions (calibration).
    (check,) = json.loads((run / "reports" / "train-002.json").read_text())["calibration"]
    assert check["name"] == "001-policy.mcap" and check["flown"] == policy_row["cost"]
    assert check["predicted_std"] > 0 and check["z"] == (check["flown"] - check["predicted"]) / check["predicted_std"]


def test_dive_seeds_are_distinct_within_and_across_campaigns() -> None:
    seeds = [dive_seed(c, i, phase) for c in range(3) for i in range(1, 100) for phase in ("train", "test")]
    seeds += [dive_seed(c, 0, "pid") for c in range(3)]
    assert len(set(seeds)) == len(seeds)


def test_hil_train_reports_on_a_run(tmp_path: Path) -> None:
    scenario = _short_waypoint(tmp_path)
    run = tmp_path / "run"
    _campaign(scenario, run, 1)  # only the random episode
    result = CliRunner().invoke(main, ["train", str(run)])
    assert result.exit_code == 0, result.output
    assert "000-random.mcap: 19 transitions" in result.output
    assert "predicted cost" in result.output and "held-out SMSE" in result.output
    assert "numerics: no retries or substitutes" in result.output
    assert (run / "reports" / "train-001.json").exists()
    again = CliRunner().invoke(main, ["train", str(run), "--json"])
    assert again.exit_code == 0, again.output
    record = json.loads(again.output.strip().splitlines()[-1])
    assert record["iteration"] == 2 and record["policy"] == "policies/policy-002.json" and "predicted_cost" in record


def test_a_refused_policy_is_replaced_by_the_best_flown_one_perturbed(tmp_path: Path) -> None:
    scenario = _short_waypoint(tmp_path)
    run = tmp_path / "run"
    _campaign(scenario, run, 2, "--breach-threshold", "1.0")  # random, then policy 1 flies
    # A threshold below zero refuses every policy: the next dive explores around policy 1.
    _campaign(scenario, run, 3, "--breach-threshold", "-1", "--on-refusal", "perturb")
    summary = json.loads((run / "summary.json").read_text())
    first, third = summary["episodes"][1], summary["episodes"][2]
    assert [e["controller"] for e in summary["episodes"]] == ["random", "policy", "perturbed"]
    assert third["policy_hash"] == first["policy_hash"] and third["predicted_cost"] is None
    trainings = json.loads((run / "campaign.json").read_text())["trainings"]
    assert trainings[1]["refused"] and trainings[1]["policy_hash"] != first["policy_hash"]
    flown = read_episode(run / third["log"])
    assert flown.metadata["controller"] == "perturbed" and flown.metadata["policy_hash"] == first["policy_hash"]
    # ...and that dive enters the next model; with --on-refusal random (the default) the next is random.
    report = _campaign(scenario, run, 4, "--breach-threshold", "-1")
    again = json.loads((run / "summary.json").read_text())
    assert again["episodes"][3]["controller"] == "random", report
    third_training = json.loads((run / "reports" / "train-003.json").read_text())
    assert any(line.startswith("002-perturbed.mcap:") for line in third_training["episodes_used"])
    assert third_training["warm_start_from"] == 2, "--warm-start last: the previous training's parameters"


def test_in_the_field_the_operator_is_asked_first_and_a_no_arms_nothing(tmp_path: Path) -> None:
    # A vehicle link (nobody listens on port 9): the campaign asks before the PID baseline's dive;
    # "n" ends it with a clear message, nothing flown, the run directory ready to resume.
    run = tmp_path / "run"
    result = CliRunner().invoke(main, ["campaign", "waypoint", "--run-dir", str(run), "--link", "mavlink:udpout:127.0.0.1:9"],
                                input="n\n")
    assert result.exit_code != 0
    assert "Arm and dive?" in result.output and "the operator declined" in result.output, result.output
    assert "stays disarmed" in result.output
    doc = json.loads((run / "campaign.json").read_text())
    assert doc["episodes"] == [] and doc["pid"] is None and not (run / "tests").exists()
    assert doc["settings"]["recipe"]["policy_seconds"] == 40.0, "in the field the wait between dives is capped"


def test_a_training_that_fails_numerically_explores_instead_and_the_next_starts_from_the_last_good_one(
        tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    import hil.learning.campaign as campaign_module
    from hil.pilco.errors import NonFiniteError

    scenario = _short_waypoint(tmp_path)
    run = tmp_path / "run"
    _campaign(scenario, run, 2)  # random, then policy 1
    real = campaign_module.train_policy
    calls = []

    def failing_once(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(kwargs.get("previous_params") is not None)
        if len(calls) == 1:
            raise NonFiniteError("expected return is not finite (injected)")
        return real(*args, **kwargs)

    monkeypatch.setattr(campaign_module, "train_policy", failing_once)
    out = _campaign(scenario, run, 4)
    assert "training failed numerically" in out
    summary = json.loads((run / "summary.json").read_text())
    assert [e["controller"] for e in summary["episodes"]] == ["random", "policy", "random", "policy"]
    trainings = json.loads((run / "campaign.json").read_text())["trainings"]
    assert trainings[1]["refused"] and "injected" in trainings[1]["failed"] and trainings[1]["policy"] is None
    assert json.loads((run / "reports" / "train-002.json").read_text())["failed"] == trainings[1]["failed"]
    assert not (run / "policies" / "params-002.npz").exists()
    assert trainings[2]["warm_start_from"] == 1 and calls == [True, True], "the third starts from policy 1's files"
    assert summary["episodes"][3]["policy_hash"] == trainings[2]["policy_hash"]


def test_cruise_start_hands_the_training_the_pid_baselines_states_past_the_window(
        tmp_path: Path, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    # The training itself is the library's (tests/pilco/test_search.py); here only what the
    # campaign hands it, so the stand-in fails numerically and the campaign explores instead.
    import hil.learning.campaign as campaign_module
    from hil.pilco.errors import NonFiniteError

    seen = []

    def record(*args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(kwargs.get("cruise"))
        raise NonFiniteError("stand-in training")

    monkeypatch.setattr(campaign_module, "train_policy", record)
    scenario, run = _short_waypoint(tmp_path), tmp_path / "run"
    assert load_scenario(str(scenario)).training.recipe.cruise_start, "the shipped waypoint file scores the cruise"
    _campaign(scenario, run, 2)
    _campaign(scenario, tmp_path / "off", 2, "--no-cruise-start")
    assert len(seen) == 2 and seen[1] is None, "the command line turns it off"
    pid = read_episode(run / "tests" / "pid.mcap")
    horizon = 20  # the 4 s window at 5 Hz
    cruise = seen[0]
    assert cruise is not None and cruise.ndim == 2
    # every PID tick past the window, less the few the dataset drops at the ends
    assert pid.controller_internals["t_s"].size - horizon - 3 <= len(cruise) <= pid.controller_internals["t_s"].size - horizon


def test_the_scenario_file_sets_the_campaign_recipe_and_the_command_line_overrides_it(tmp_path: Path) -> None:
    # The shipped depth file explores with the PID perturbed, penalises breaches by 1 and warm-starts
    # from the best policy; --policy-init pid (not in the file) starts the first policy from a fit of
    # the PID's commands, and a policy-init for an RBF policy is refused before anything flies.
    text = resources.files("hil.scenarios").joinpath("depth.toml").read_text()
    scenario = tmp_path / "depth-short.toml"
    scenario.write_text(re.sub(r"(?m)^duration_s = [0-9.]+", "duration_s = 4.0", text, count=1))
    assert load_scenario(str(scenario)).training.duration_s == 4.0
    run = tmp_path / "run"
    _campaign(scenario, run, 2, "--policy-init", "pid")
    doc = json.loads((run / "campaign.json").read_text())
    assert [e["controller"] for e in doc["episodes"]] == ["pid-perturbed", "policy"]
    assert {k: doc["settings"]["recipe"][k] for k in ("exploration", "limit_penalty", "warm_start", "policy_init")} == {
        "exploration": "pid", "limit_penalty": 1.0, "warm_start": "best", "policy_init": "pid"}
    assert read_episode(run / doc["episodes"][0]["log"]).metadata["controller"] == "pid-perturbed"
    report = json.loads((run / "reports" / "train-001.json").read_text())
    assert any("least-squares fit of 40 demonstrated actions" in n for n in report["notes"]), report["notes"]
    # The command line wins over the file.
    other = tmp_path / "other"
    _campaign(scenario, other, 1, "--explore", "random", "--limit-penalty", "3")
    doc = json.loads((other / "campaign.json").read_text())
    recipe = doc["settings"]["recipe"]
    assert doc["episodes"][0]["controller"] == "random" and recipe["limit_penalty"] == 3.0
    assert recipe["breach_threshold"] == Recipe().breach_threshold, "set by neither: the default"
    assert recipe["revive_saturated"] is load_scenario(str(scenario)).training.recipe.revive_saturated is True
    rbf = tmp_path / "depth-rbf.toml"
    rbf.write_text(scenario.read_text().replace('policy_kind = "linear"', 'policy_kind = "rbf"')
                   .replace("channels =", "# channels ="))
    result = CliRunner().invoke(main, ["campaign", str(rbf), "--run-dir", str(tmp_path / "rbf"), "--policy-init", "pid", "--yes"])
    assert result.exit_code != 0 and "fits a linear policy" in result.output, result.output
    assert not (tmp_path / "rbf").exists()
