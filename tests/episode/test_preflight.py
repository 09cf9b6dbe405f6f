"""The preflight checklist: passes on a healthy vehicle, fails (and arms nothing) on an injected fault."""

from __future__ import annotations

import asyncio
import json

import pytest
from click.testing import CliRunner

from hil.cli import main
from hil.commands.compose import make_link
from hil.episode.preflight import PreflightLimits, require, run_preflight
from hil.episode.states import PreflightError
from hil.errors import ExitCode


def _preflight(faults: tuple[str, ...] = (), *, hide_faults: bool = False):  # type: ignore[no-untyped-def]
    async def body():  # type: ignore[no-untyped-def]
        link = make_link("sil:", faults=faults)
        if hide_faults:  # a vehicle that cannot tell its rudder is stuck: only the sweep can
            link.firmware.plant.active_faults = lambda: ()  # type: ignore[attr-defined]
        try:
            report = await run_preflight(link)
            return report, link.status
        finally:
            await link.close()

    return asyncio.run(body())


def test_a_healthy_sil_vehicle_passes_every_check_and_ends_disarmed() -> None:
    report, status = _preflight()
    assert report.passed, report.checks
    assert [c.name for c in report.checks] == ["link", "telemetry", "depth", "attitude", "actuator.rudder",
                                               "actuator.elevator", "actuator.propeller", "deadman"]
    assert report.depth_offset_m is not None and abs(report.depth_offset_m) < 0.5
    assert status is not None and not status.armed
    require(report)  # raises nothing


def test_a_stuck_rudder_the_vehicle_reports_fails_before_anything_is_armed() -> None:
    report, status = _preflight(("stuck:rudder=0@0",))
    assert report.failed == ["actuator.rudder"] and "stuck:rudder" in report.checks[-1].detail
    assert "arm" not in [c.name for c in report.checks] and status is not None and not status.armed
    with pytest.raises(PreflightError, match="actuator.rudder"):
        require(report)


def test_a_stuck_rudder_the_vehicle_does_not_report_fails_the_sweep() -> None:
    report, status = _preflight(("stuck:rudder=0@0",), hide_faults=True)
    assert report.failed == ["actuator.rudder"], report.checks
    rudder = next(c for c in report.checks if c.name == "actuator.rudder")
    assert "worst error 5.00 deg" in rudder.detail
    assert status is not None and not status.armed, "disarmed again after the sweep"


def test_frozen_telemetry_fails_the_freshness_check() -> None:
    report, _ = _preflight(("dropout:depth@0",))
    assert "telemetry" in report.failed and "depth.depth_m" in report.checks[1].detail


def test_hil_preflight_exits_4_naming_the_failed_check() -> None:
    result = CliRunner().invoke(main, ["preflight", "--link", "sil:", "--fault", "stuck:rudder=0@0"])
    assert result.exit_code == ExitCode.PREFLIGHT_FAILED, result.output
    assert "FAIL  actuator.rudder" in result.output and result.output.strip().splitlines()[-1].startswith("Error: ")
    ok = CliRunner().invoke(main, ["preflight", "--link", "sil:", "--json"])
    assert ok.exit_code == 0 and json.loads(ok.output)["passed"] is True


def test_limits_are_a_typed_value() -> None:
    assert PreflightLimits().deadman_s == 0.5 and PreflightLimits(fin_rad=0.05).fin_rad == 0.05


def test_a_dive_records_its_preflight_or_that_it_was_skipped(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from hil.logs import read_episode

    for mode, check in (("always", lambda p: p["passed"] is True and len(p["checks"]) == 8),
                        ("skip", lambda p: p == {"skipped": True, "why": "--preflight skip"}),
                        ("auto", lambda p: p["skipped"] is True)):  # sil: is no vehicle link
        out = tmp_path / mode
        result = CliRunner().invoke(main, ["dive", "--controller", "constant", "--command", "1500,0,0", "--duration",
                                           "3", "--log-dir", str(out), "--preflight", mode, "--json"])
        assert result.exit_code == 0, result.output
        doc = json.loads(result.output.strip().splitlines()[-1])
        assert check(doc["preflight"]), (mode, doc["preflight"])
        (log,) = out.glob("*.mcap")
        assert read_episode(log).metadata["preflight"] == doc["preflight"]
        assert doc["outcome"] == "timed_out" and doc["exit_code"] == 0 and doc["log"] == str(log)


def test_a_dive_whose_preflight_fails_arms_nothing_and_exits_4(tmp_path) -> None:  # type: ignore[no-untyped-def]
    result = CliRunner().invoke(main, ["dive", "--controller", "constant", "--command", "1500,0,0", "--duration", "3",
                                       "--log-dir", str(tmp_path), "--preflight", "always", "--fault", "stuck:rudder=0@0"])
    assert result.exit_code == ExitCode.PREFLIGHT_FAILED, result.output
    assert "FAIL  actuator.rudder" in result.output and not list(tmp_path.glob("*.mcap"))


def _preflight_on(plant_depth: float = 0.0, **link_options):  # type: ignore[no-untyped-def]
    from firmware_iface.registry import open_link
    from hil.commands.compose import build_plant

    async def body():  # type: ignore[no-untyped-def]
        link = open_link("sil:", plant=build_plant(eta=[0.0, 0.0, plant_depth, 0.0, 0.0, 0.0]), **link_options)
        try:
            return await run_preflight(link)
        finally:
            await link.close()

    return asyncio.run(body())


def test_a_vehicle_below_the_surface_fails_the_depth_check_and_is_not_armed() -> None:
    report = _preflight_on(plant_depth=3.0)
    assert report.failed == ["depth"] and report.depth_offset_m is None
    assert "actuator.rudder" not in [c.name for c in report.checks], "no sweep after a failed passive check"


def test_a_deadman_slower_than_the_checklist_allows_fails() -> None:
    report = _preflight_on(deadman_s=3.0)
    assert report.failed == ["deadman"], report.checks
