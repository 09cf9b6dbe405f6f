"""``hil review`` and ``hil recover`` through click's CliRunner, and the numbers behind them."""

from __future__ import annotations

import csv
import math
import pathlib

import numpy as np
import pytest
from click.testing import CliRunner

from .synth import DEPTH_TARGET_M, HEADING_TARGET_RAD, state_at, write_episode
from firmware_iface.messages import TELEMETRY_FIELDS
from hil.cli import main
from hil.logs import EpisodeLogWriter, read_episode
from hil.logs.plots import PLOT_NAMES
from hil.logs.summary import summarize

N = 150
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def dive(tmp_path_factory) -> pathlib.Path:
    return write_episode(tmp_path_factory.mktemp("review") / "dive.mcap", N)


def test_review_writes_the_pngs_and_the_csv(dive: pathlib.Path, tmp_path: pathlib.Path) -> None:
    out, csv_path = tmp_path / "plots", tmp_path / "tel.csv"
    result = CliRunner().invoke(main, ["review", str(dive), "--out", str(out), "--csv", str(csv_path)],
                                env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    for name in PLOT_NAMES:
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == PNG_MAGIC and png.stat().st_size > 10_000, name
    with open(csv_path, newline="") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert header[: 1 + len(TELEMETRY_FIELDS)] == ["t_s", *TELEMETRY_FIELDS]
    assert header[1 + len(TELEMETRY_FIELDS):][:12] == [f"nav_{k}" for k in ("x", "y", "z", "phi", "theta", "psi",
                                                                              "u", "v", "w", "p", "q", "r")]
    assert "nav_P_diag_11" in header
    assert len(body) == N and all(len(r) == len(header) for r in body)
    col = {name: i for i, name in enumerate(header)}
    assert float(body[42][col["t_s"]]) == pytest.approx(4.2)
    assert float(body[42][col["nav_z"]]) == state_at(42)["z"]
    assert body[7][col["depth_m"]] == ""  # the NaN reading
    assert body[3][col["north_m"]] == "" and body[10][col["north_m"]] != ""  # fix every 10th tick
    # The summary names the numbers a reviewer looks for.
    text = result.output
    assert "duration" in text and "14.9 s" in text
    assert "max depth" in text and f"{max(state_at(i)['z'] for i in range(N)):.2f} m" in text
    assert "envelope.elevator_clip" in text and "20" in text
    assert "rmse_depth_m" in text and "12.5" in text  # results: error and cost


def test_tracking_errors_from_metadata_targets(dive: pathlib.Path) -> None:
    s = summarize(read_episode(dive))
    by_key = {e.key: e for e in s.tracking}
    assert set(by_key) == {"z", "psi"} and {e.source for e in s.tracking} == {"targets"}
    expected_z = np.array([state_at(i)["z"] - DEPTH_TARGET_M for i in range(N)])
    np.testing.assert_allclose(by_key["z"].error, expected_z)
    assert by_key["z"].rms == pytest.approx(float(np.sqrt(np.mean(expected_z**2))))
    assert by_key["psi"].max_abs == pytest.approx(HEADING_TARGET_RAD)
    assert s.cost == 12.5 and s.result_errors == {"rmse_depth_m": 0.42}
    assert s.events_by_level == {"WARNING": 20, "INFO": 1}
    assert s.stage_cost_sum == pytest.approx(sum(1 - math.exp(-i * 0.1) for i in range(N)))


def test_breakpoint_targets_internal_references_and_heading_wrap(tmp_path) -> None:
    path = tmp_path / "wrap.mcap"
    targets = {"depth": [[0.0, 1.0], [5.0, 2.0]]}
    with EpisodeLogWriter(path, {"targets": targets}) as log:
        for i in range(100):
            t = i * 0.1
            state = {k: 0.0 for k in ("x", "y", "z", "phi", "theta", "u", "v", "w", "p", "q", "r")}
            state["z"] = 1.5
            state["psi"] = math.radians(179.0)
            log.telemetry_filtered(t, state)
            log.controller_internals(t, {"psi_ref": math.radians(-179.0), "u_d": 0.5, "z_d": 9.0})
    errors = {e.key: e for e in summarize(read_episode(path)).tracking}
    assert errors["z"].error[0] == pytest.approx(0.5) and errors["z"].error[-1] == pytest.approx(-0.5)
    assert errors["z"].source == "targets"  # the metadata target wins over z_d
    assert errors["psi"].source == "internals" and errors["u"].source == "internals"
    np.testing.assert_allclose(errors["u"].error, -0.5)  # u_d, Fossen's "desired"
    np.testing.assert_allclose(errors["psi"].error, math.radians(-2.0))  # 179 vs -179: 2 deg, not 358


def test_review_of_an_empty_log_plots_next_to_it(tmp_path) -> None:
    path = tmp_path / "bare.mcap"
    with EpisodeLogWriter(path, {"scenario": "bare"}):
        pass  # no message at all: every plot says so instead of failing
    result = CliRunner().invoke(main, ["review", str(path), "--csv", str(tmp_path / "e.csv")], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    out = tmp_path / "bare_review"  # the default: next to the log
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{n}.png" for n in PLOT_NAMES)
    assert "missing metadata" in result.output and "controller/policy" in result.output
    assert "scenario," not in result.output  # the scenario is there
    assert (tmp_path / "e.csv").read_text().splitlines()[0].startswith("t_s,time_s,depth_m")


def test_review_of_a_killed_log_says_recovered(tmp_path) -> None:
    full = write_episode(tmp_path / "full.mcap", 600).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full[: len(full) // 2])
    result = CliRunner().invoke(main, ["review", str(cut), "--no-plots"], env={"COLUMNS": "200"})
    assert result.exit_code == 0, result.output
    assert "recovered" in result.output and "yes" in result.output


def test_review_of_a_garbage_file_is_one_clear_line(tmp_path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file at all")
    result = CliRunner().invoke(main, ["review", str(bad)])
    assert result.exit_code == 1
    assert result.output.startswith("Error: LogCorrupt:") and "not an MCAP file" in result.output
    assert len(result.output.strip().splitlines()) == 1 and isinstance(result.exception, SystemExit), result.exception


def test_recover_command(tmp_path) -> None:
    full = write_episode(tmp_path / "full.mcap", 600).read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full[: int(len(full) * 0.7)])
    result = CliRunner().invoke(main, ["recover", str(cut)])
    assert result.exit_code == 0, result.output
    out = tmp_path / "cut.recovered.mcap"
    assert "kept" in result.output and str(out) in result.output
    ep = read_episode(out)
    assert not ep.recovered and ep.metadata["scenario"] == "depth_heading_step"
    assert 0 < len(ep.telemetry_raw["t_s"]) < 600

    result = CliRunner().invoke(main, ["recover", str(cut), "-o", str(tmp_path / "x.mcap")])
    assert result.exit_code == 0 and (tmp_path / "x.mcap").exists()

    # A file whose every chunk is damaged: nothing kept is an error, not a success.
    damaged = bytearray(full)
    for offset in range(200, len(damaged) - 200, 97):
        damaged[offset] ^= 0xFF
    (tmp_path / "damaged.mcap").write_bytes(bytes(damaged))
    result = CliRunner().invoke(main, ["recover", str(tmp_path / "damaged.mcap"), "-o", str(tmp_path / "d.mcap")])
    assert result.exit_code == 1 and "no message could be recovered" in result.output, result.output

    (tmp_path / "junk.mcap").write_bytes(b"junk")
    result = CliRunner().invoke(main, ["recover", str(tmp_path / "junk.mcap")])
    assert result.exit_code == 1 and "not an MCAP file" in result.output
    assert isinstance(result.exception, SystemExit), "an expected error, not a crash"


def test_review_json_and_report_for_scripts(dive, tmp_path) -> None:
    import json

    result = CliRunner().invoke(main, ["review", str(dive), "--no-plots", "--json", "--report", str(tmp_path / "r.html")])
    assert result.exit_code == 0, result.output
    doc = json.loads(result.stdout.strip().splitlines()[0])
    assert doc["metadata"]["scenario"] == "depth_heading_step" and doc["duration_s"] > 0
    assert any(k.startswith("z ") for k in doc["tracking"]) and all(v["rms"] >= 0 for v in doc["tracking"].values())
    html = (tmp_path / "r.html").read_text()
    assert html.startswith("<!DOCTYPE html>") and html.count("<img") >= 8 and "http://" not in html and "https://" not in html
