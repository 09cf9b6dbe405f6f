"""``hil dive``: run one episode through the episode manager and log it to MCAP."""

from __future__ import annotations

import datetime as _dt
import json
import math
from pathlib import Path

import click
from rich.console import Console

from firmware_iface.messages import ActuatorCommand
from hil.commands.compose import make_link
from hil.commands.foxglove_options import foxglove_options, foxglove_view
from hil.commands.live import LiveStatus
from hil.commands.preflight import PREFLIGHT_MODES, checked_before_arming, print_report
from hil.commands.signals import run_stoppable
from hil.control.base import Controller
from hil.control.constant import ConstantController
from hil.episode.session import run_dive
from hil.episode.states import EpisodeResult, Outcome, PreflightError
from hil.errors import ExitCode
from hil.navigation.ekf import NavNoise
from hil.safety.config import EnvelopeConfig, load_envelope, tightened_by
from hil.scenario import Scenario, load_scenario
from hil.scenario.kinds import controller_names

OUTCOME_EXIT = {
    Outcome.COMPLETED: ExitCode.OK,
    Outcome.TIMED_OUT: ExitCode.OK,
    Outcome.ABORTED: ExitCode.ABORTED,
    Outcome.CANCELLED: ExitCode.INTERRUPTED,
    Outcome.PREFLIGHT_FAILED: ExitCode.PREFLIGHT_FAILED,
}
"""A dive's exit status by its outcome (README, "Exit codes"): a dive that ran its planned duration
(a path) did what it was asked, like one that completed its task."""


def parse_constant(text: str) -> ActuatorCommand:
    """``RPM,RUDDER_DEG,ELEVATOR_DEG`` -> ActuatorCommand. Raises click.BadParameter."""
    try:
        rpm, rudder, elevator = (float(v) for v in text.split(","))
    except ValueError:
        raise click.BadParameter("expected RPM,RUDDER_DEG,ELEVATOR_DEG, e.g. 3000,0,15", param_hint="--command") from None
    return ActuatorCommand(rpm, math.radians(rudder), math.radians(elevator))


def build_controller(kind: str, scenario: Scenario | None, command: str | None, policy: Path | None,
                     envelope: EnvelopeConfig) -> Controller:
    """The controller named on the command line."""
    if kind == "constant":
        if command is None:
            raise click.UsageError("--controller constant needs --command RPM,RUDDER_DEG,ELEVATOR_DEG")
        return ConstantController(parse_constant(command))
    if scenario is None:
        raise click.UsageError(f"--controller {kind} needs --scenario")
    if kind == "policy":
        if policy is None:
            raise click.UsageError("--controller policy needs --policy FILE")
        from hil.learning.controllers import PolicyController
        from hil.learning.spec import learning_spec

        return PolicyController.from_file(policy, learning_spec(scenario, envelope), "test")
    return scenario.make_controller(kind)


def default_log_path(log_dir: Path, label: str, seed: int) -> Path:
    """``LOG_DIR/dive-<UTC time>-<label>-s<seed>.mcap``."""
    stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%dT%H%M%S")
    return log_dir / f"dive-{stamp}-{label}-s{seed}.mcap"


@click.command("dive")
@foxglove_options
@click.option("--link", "url", default="sil:", show_default=True, help="Link URL: sil:, mavlink:..., can:...")
@click.option("--scenario", "scenario_name", default=None, help="Scenario name (waypoint, depth, depth3, path) or TOML file.")
@click.option("--controller", "controller_kind", default="pid", show_default=True,
              type=click.Choice([*controller_names(), "policy", "constant"]),
              help="Which controller flies: a baseline of the scenario's kind, a learned policy, or a constant command.")
@click.option("--command", default=None, metavar="RPM,RUD_DEG,ELEV_DEG", help="The command of --controller constant.")
@click.option("--policy", "policy_file", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
              help="Policy file for --controller policy.")
@click.option("--envelope", "envelope_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Safety envelope TOML (the packaged default if omitted); a scenario can only tighten it.")
@click.option("--log-dir", type=click.Path(file_okay=False, path_type=Path), default=Path("dives"), show_default=True)
@click.option("--duration", type=float, default=None, help="Episode length, s (the scenario's by default).")
@click.option("--rate", type=float, default=None, help="Control rate, Hz (the scenario's, or 10).")
@click.option("--seed", type=int, default=0, show_default=True, help="SIL seed: noise and start-state draw.")
@click.option("--noise", type=float, default=None, help="SIL sensor noise variance (the scenario's by default).")
@click.option("--fault", "faults", multiple=True, metavar="SPEC", help="SIL fault, e.g. nan:depth@10 (repeatable).")
@click.option("--realtime/--virtual-time", default=False, show_default=True, help="Run the SIL plant on the wall clock.")
@click.option("--navigation", type=click.Choice(["ekf", "raw"]), default="ekf", show_default=True,
              help="What controllers see: the navigation filter, or raw sensor readings (no observer).")
@click.option("--preflight", "preflight", type=click.Choice(PREFLIGHT_MODES), default="auto", show_default=True,
              help="The preflight checklist before arming (hil preflight): auto runs it on a vehicle link, not on "
                   "sil:; skip is recorded in the dive's log.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as one JSON object (for scripts).")
def dive_command(
    url: str, scenario_name: str | None, controller_kind: str, command: str | None, policy_file: Path | None,
    envelope_file: Path | None, log_dir: Path, duration: float | None, rate: float | None, seed: int,
    noise: float | None, faults: tuple[str, ...], realtime: bool, navigation: str, preflight: str, as_json: bool,
) -> None:
    """Run one dive (episode) and log it. The envelope is validated before anything is armed."""
    scenario = load_scenario(scenario_name) if scenario_name else None
    envelope = load_envelope(envelope_file)
    if scenario is not None:
        envelope = tightened_by(envelope, scenario.envelope)
    controller = build_controller(controller_kind, scenario, command, policy_file, envelope)
    rate_hz = rate if rate is not None else (scenario.control_rate_hz if scenario else 10.0)
    if duration is None:
        duration = scenario.duration_s("test") if scenario is not None else 60.0
    link = make_link(url, scenario=scenario, seed=seed, noise=noise, faults=faults, realtime=realtime)
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = default_log_path(log_dir, scenario.name if scenario else controller_kind, seed)
    metadata = {
        "scenario": scenario.name if scenario else None,
        "scenario_source": scenario.source if scenario else None,
        "controller": controller_kind,
        "policy_hash": getattr(controller, "policy_hash", None),
        "seed": seed,
        "faults": list(faults),
        "navigation": navigation,
    }
    metrics = scenario.metrics if scenario is not None else None
    view = foxglove_view()
    scene, sink = view.scene(envelope, scenario, duration_s=duration), view.start()

    console = Console(stderr=True)

    async def fly() -> EpisodeResult:
        await checked_before_arming(link, preflight, metadata, None if as_json else print_report)
        return await run_dive(
            link, controller, envelope, rate_hz=rate_hz, duration_s=duration, log_path=log_path,
            metadata=metadata, nav_noise=NavNoise.uniform(max(noise if noise is not None else (scenario.noise_variance if scenario else 0.005), 1e-4)),
            metrics=metrics, on_tick=live, raw_navigation=navigation == "raw", scene=scene, sink=sink,
        )  # fmt: skip

    with LiveStatus(console) as live:
        result = run_stoppable(fly())
    task = metrics(result) if metrics is not None else {}
    if as_json:
        click.echo(json.dumps({"outcome": result.outcome.value, "reason": result.reason, "ticks": result.ticks,
                               "duration_s": result.duration_s, "envelope_events": len(result.events),
                               "metrics": task, "log": str(log_path), "preflight": metadata.get("preflight"),
                               "exit_code": int(OUTCOME_EXIT[result.outcome])}, default=str))
    else:
        if live.last_line:
            click.echo(live.last_line)
        click.echo(f"{result.outcome.value}: {result.reason} ({result.ticks} ticks, {result.duration_s:.1f} s, "
                   f"{len(result.events)} envelope events)")
        for key, value in task.items():
            click.echo(f"  {key}: {value}")
        click.echo(f"log: {log_path}")
    _exit_for(result)


def _exit_for(result: EpisodeResult) -> None:
    """End the command with the outcome's exit status (0 for a dive that did what it was asked)."""
    if result.outcome is Outcome.PREFLIGHT_FAILED:
        raise PreflightError(f"preflight failed, the vehicle was not armed: {result.reason}")
    code = OUTCOME_EXIT[result.outcome]
    if code != ExitCode.OK:
        raise click.exceptions.Exit(int(code))
