"""The paper's tasks flown by the PID baselines through ``hil dive``, results in the log and review."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from hil.cli import main
from hil.logs import read_episode


def _dive(tmp_path: Path, *args: str) -> Path:
    result = CliRunner().invoke(main, ["dive", "--log-dir", str(tmp_path), *args])
    assert result.exit_code == 0, result.output
    (log,) = tmp_path.glob("*.mcap")
    return log


def test_waypoint_pid_reaches_both_targets_and_reports_arrival(tmp_path: Path) -> None:
    log = _dive(tmp_path, "--scenario", "waypoint", "--controller", "pid", "--seed", "1")
    ep = read_episode(log)
    assert ep.results["reached_all_targets"] is True
    assert 100.0 < ep.results["arrival_time_s"] < 240.2, "no slower than the paper's PID"
    assert ep.metadata["scenario"] == "waypoint" and ep.metadata["navigation"] == "ekf"
    f = ep.telemetry_filtered
    assert ((f["x"][-1] - 90) ** 2 + (f["y"][-1] - 100) ** 2 + (f["z"][-1] - 10) ** 2) ** 0.5 < 1.5
    review = CliRunner().invoke(main, ["review", str(log), "--no-plots"])
    assert review.exit_code == 0 and "arrival_time_s" in review.output


def test_depth_pid_holds_five_metres(tmp_path: Path) -> None:
    ep = read_episode(_dive(tmp_path, "--scenario", "depth", "--controller", "pid", "--seed", "2"))
    assert ep.results["reached_all_targets"] is True
    assert ep.results["depth_rmse_m"] < 0.5


@pytest.mark.parametrize("navigation", ["ekf", "raw"])
def test_path_los_pid_reports_rmse(tmp_path: Path, navigation: str) -> None:
    ep = read_episode(_dive(tmp_path, "--scenario", "path", "--controller", "pid", "--navigation", navigation))
    assert ep.metadata["navigation"] == navigation
    assert ep.results["outcome"] == "timed_out" and not ep.results["aborted"]
    assert 0.3 < ep.results["rmse_m"] < 2.5, "of the order of the paper's 1.214 m"
    parts = [ep.results[f"{k}_rmse_m"] for k in ("along", "cross", "vertical")]
    assert sum(p**2 for p in parts) == pytest.approx(ep.results["rmse_m"] ** 2, rel=1e-9)
    assert min(parts) > 0.0
