"""``hil campaign`` and ``hil train``: PILCO learning through the episode manager, resumable."""

from __future__ import annotations

import asyncio
import json
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table

from firmware_iface.link import Link
from hil.commands.compose import make_link
from hil.commands.foxglove_options import flyer_dive_options, foxglove_options, foxglove_view
from hil.commands.preflight import PREFLIGHT_MODES, checked_before_arming, print_report
from hil.commands.recipe_options import recipe_options, recipe_overrides
from hil.commands.signals import run_stoppable
from hil.commands.tables import WIDE, console_is_terminal
from hil.control.base import Controller
from hil.episode.session import run_dive
from hil.episode.states import EpisodeResult
from hil.errors import ConfigError, HilError
from hil.learning.runstate import RunState, dumps
from hil.learning.settings import CampaignSettings
from hil.learning.spec import learning_spec
from hil.navigation.ekf import NavNoise
from hil.safety.config import EnvelopeConfig, load_envelope, tightened_by
from hil.scenario import Scenario, load_scenario

if TYPE_CHECKING:  # the learning side (JAX) is imported when a campaign runs, not for --help
    from hil.learning.campaign import Campaign, CampaignHooks

class TrainingFailed(HilError):
    """``hil train``'s training failed numerically; no policy was written."""


COLUMNS = {"index": "#", "controller": "ctrl", "cost": "cost", "predicted_cost": "pred", "breach_probability": "p_brch",
           "metric": "metric", "reached_all_targets": "all_tgt", "test_aborted": "test_abrt", "aborted": "abrt",
           "envelope_events": "events", "train_seconds": "train_s"}


class SilFlyer:
    """Each dive on a fresh embedded SIL plant, its start state drawn from the dive's seed."""

    field = False
    preflight = "auto"
    """``--preflight``: the checklist before the campaign's first dive (``hil.commands.preflight``)."""

    def __init__(self, url: str, scenario: Scenario, envelope: EnvelopeConfig, plant: str | None = None) -> None:
        self.url, self.scenario, self.envelope, self.plant = url, scenario, envelope, plant
        self._checked = False

    async def _before_first_dive(self, link: Link, metadata: dict[str, Any]) -> None:
        """The preflight (or the record that it was skipped) in the first dive's metadata."""
        if not self._checked:
            await checked_before_arming(link, self.preflight, metadata, print_report)
            self._checked = True

    async def fly(self, controller: Controller, *, duration_s: float, log_path: Path, seed: int,
                  metadata: dict[str, Any]) -> EpisodeResult:
        """One virtual-time dive."""
        link = make_link(self.url, scenario=self.scenario, seed=seed,
                         params_file=Path(self.plant) if self.plant else None)
        try:
            await self._before_first_dive(link, metadata)
            return await run_dive(link, controller, self.envelope, rate_hz=self.scenario.control_rate_hz,
                                  duration_s=duration_s, log_path=log_path, metadata=metadata,
                                  nav_noise=NavNoise.uniform(max(self.scenario.noise_variance, 1e-4)),
                                  **flyer_dive_options(self, metadata, duration_s))
        finally:
            await link.close()

    async def watch_health(self, stop: asyncio.Event, log_path: Path) -> None:
        """Nothing to watch: the embedded plant only exists during a dive."""
        await stop.wait()


class FieldFlyer(SilFlyer):
    """A real vehicle (or an external SIL process) on one link kept open for the whole campaign."""

    field = True

    def __init__(self, url: str, scenario: Scenario, envelope: EnvelopeConfig) -> None:
        super().__init__(url, scenario, envelope)
        self.link: Link = make_link(url)

    async def fly(self, controller: Controller, *, duration_s: float, log_path: Path, seed: int,
                  metadata: dict[str, Any]) -> EpisodeResult:
        """One real-time dive over the open link."""
        await self._before_first_dive(self.link, metadata)
        return await run_dive(self.link, controller, self.envelope, rate_hz=self.scenario.control_rate_hz,
                              duration_s=duration_s, log_path=log_path, metadata=metadata,
                              nav_noise=NavNoise.uniform(max(self.scenario.noise_variance, 1e-4)),
                              **flyer_dive_options(self, metadata, duration_s))

    async def watch_health(self, stop: asyncio.Event, log_path: Path) -> None:
        """Log heartbeat age, rates and drops once a second while the vehicle sits disarmed."""
        with log_path.open("a") as fh:
            while not stop.is_set():
                h = self.link.health()
                fh.write(json.dumps({"wall_time": time.time(), "connected": h.connected, "heartbeat_age_s": h.heartbeat_age_s,
                                     "rx_rates_hz": h.rx_rates_hz, "dropped": h.dropped, "last_error": h.last_error,
                                     "armed": bool(self.link.status and self.link.status.armed)}) + "\n")
                fh.flush()
                try:
                    await asyncio.wait_for(stop.wait(), 1.0)
                except TimeoutError:
                    pass


def _table(rows: list[dict[str, Any]], metric: str) -> Table:
    table = Table(title=f"episodes (metric: {metric})")
    for col, header in COLUMNS.items():
        table.add_column(header, justify="right")
    for row in rows:
        cells = []
        for col in COLUMNS:
            value = row.get(metric if col == "metric" else col)
            cells.append("" if value is None else f"{value:.3g}" if isinstance(value, float) else str(value))
        table.add_row(*cells)
    return table


def comparison_table(summary: dict[str, Any]) -> Table:
    """PILCO vs PID vs the paper, on the task metric."""
    metric, paper = summary["metric"], summary.get("paper") or {}
    best, pid = summary.get("pilco_best") or {}, summary.get("pid") or {}
    t = Table(title=f"{summary['scenario']}: {metric}")
    for col in ("", "ours", "paper"):
        t.add_column(col, justify="right")
    t.add_row("PID", _fmt(pid.get(metric)), _fmt(paper.get("pid")))
    t.add_row("PILCO (best tested policy)", _fmt(best.get(metric)), _fmt(paper.get("pilco")))
    t.add_row("first successful episode", _fmt(summary.get("first_success_episode")), _fmt(paper.get("episodes")))
    return t


def _fmt(v: Any) -> str:
    return "-" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)


def _setup(scenario_name: str, envelope_file: Path | None) -> tuple[Scenario, EnvelopeConfig]:
    scenario = load_scenario(scenario_name)
    return scenario, tightened_by(load_envelope(envelope_file), scenario.envelope)


def open_campaign(settings: CampaignSettings, run_dir: Path, envelope_file: Path | None = None,
                  hooks: CampaignHooks | None = None, preflight: str = "auto") -> Campaign:
    """The campaign of ``settings`` in ``run_dir`` (resumed if the directory holds it): each dive on
    a fresh embedded plant on ``sil:``, else over one link to the vehicle, kept open. ``preflight``:
    the checklist before the first dive (``hil.commands.preflight.PREFLIGHT_MODES``).

    Raises:
        ConfigError, ScenarioError, RunDirError, LinkError: the settings do not fit, or the link.
    """
    scenario, envelope = _setup(settings.scenario_file, envelope_file)
    spec = learning_spec(scenario, envelope)
    if settings.recipe.policy_init == "pid" and spec.policy_kind != "linear":
        raise ConfigError(f"policy_init pid fits a linear policy; {scenario.name}'s policy is {spec.policy_kind}")
    if settings.plant is not None and not settings.embedded:
        raise ConfigError("a plant parameter file varies the embedded SIL plant: it needs --link sil:")
    state = RunState.open(run_dir, settings)
    flyer = (SilFlyer(settings.link, scenario, envelope, settings.plant) if settings.embedded
             else FieldFlyer(settings.link, scenario, envelope))
    flyer.preflight = preflight
    from hil.learning.campaign import Campaign, CampaignHooks

    return Campaign(state, spec, flyer, hooks or CampaignHooks())


def finish_campaign(campaign: Campaign, summary: dict[str, Any]) -> list[Path]:
    """Write ``summary.json`` and the campaign's plots into its run directory; the plots' paths."""
    from hil.learning.plots import write_campaign_plots

    root = campaign.state.root
    (root / "summary.json").write_text(dumps(summary))
    return write_campaign_plots(root, summary)


@click.command("campaign")
@foxglove_options
@click.argument("scenario_name", metavar="SCENARIO")
@click.option("--run-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Run directory (resumed if it holds this campaign). Default: runs/SCENARIO-sSEED.")
@click.option("--link", "url", default="sil:", show_default=True, help="sil: (embedded plant) or a vehicle URL.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--episodes", type=click.IntRange(min=0), default=10, show_default=True,
              help="Learning dives in all (exploration + policy).")
@click.option("--random-episodes", type=click.IntRange(min=0), default=2, show_default=True,
              help="Exploration dives before the first training.")
@click.option("--stop-on-success/--all-episodes", default=False, show_default=True)
@recipe_options
@click.option("--plant", type=click.Path(dir_okay=False, exists=True, path_type=Path), default=None,
              help="Plant parameter table TOML for the embedded SIL plant (a vehicle variant; sil: only).")
@click.option("--envelope", "envelope_file", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--preflight", type=click.Choice(PREFLIGHT_MODES), default="auto", show_default=True,
              help="The preflight checklist before the first dive: auto runs it on a vehicle link; skip is logged.")
@click.option("--yes", is_flag=True, help="Do not ask before each dive (SIL, CI).")
def campaign_command(scenario_name: str, run_dir: Path | None, url: str, plant: Path | None,
                     envelope_file: Path | None, preflight: str, **options: Any) -> None:
    """Learn SCENARIO's controller with PILCO: explore, then train and dive, side by side with PID.

    The learning recipe is the scenario file's [training] section; each recipe option overrides one key.
    """
    scenario = load_scenario(scenario_name)
    recipe = scenario.training.recipe.with_overrides(**recipe_overrides(options))
    source = Path(scenario_name)
    settings = CampaignSettings(
        scenario=scenario.name,
        scenario_file=str(source.resolve()) if source.is_file() else scenario_name,
        link=url, recipe=recipe, plant=str(plant.resolve()) if plant else None, **options,
    ).resolved()
    run_dir = run_dir or Path("runs") / f"{settings.scenario}-s{settings.seed}"
    console = Console(width=None if console_is_terminal() else WIDE)
    campaign = open_campaign(settings, run_dir, envelope_file, preflight=preflight)
    progress = Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                        console=console, transient=True)
    bar = progress.add_task("learning dives", total=settings.episodes, completed=len(campaign.state.episodes))

    def on_episode(row: dict[str, Any]) -> None:
        progress.advance(bar)
        console.print(_table([row], campaign.metric))

    def on_stage(text: str) -> None:
        progress.update(bar, description=text)
        console.log(text)

    def confirm(prompt: str) -> bool:
        progress.stop()
        try:
            return click.confirm(prompt, default=False)
        finally:
            progress.start()

    foxglove_view().attach(campaign.flyer)  # the dives' scene and origin, and --foxglove's live server
    from hil.learning.campaign import CampaignHooks

    campaign.hooks = CampaignHooks(on_episode=on_episode, on_stage=on_stage, confirm=confirm)
    if campaign.state.episodes:
        console.log(f"resuming {run_dir}: {len(campaign.state.episodes)} episodes, "
                    f"{len(campaign.state.trainings)} trainings done")
    with progress:
        summary = run_stoppable(campaign.run())
    plots = finish_campaign(campaign, summary)
    console.print(_table(summary["episodes"], campaign.metric))
    console.print(comparison_table(summary))
    console.print(f"summary: {run_dir / 'summary.json'}; plots: {', '.join(p.name for p in plots)}")
    best = (summary.get("pilco_best") or {}).get("policy")
    if best:  # the best test's policy, not the last training's
        console.print(f"best policy: {run_dir / best} (hil dive --controller policy --policy FILE)", soft_wrap=True)


@click.command("train")
@click.argument("run_dir", type=click.Path(file_okay=False, exists=True, path_type=Path))
@click.option("--envelope", "envelope_file", type=click.Path(dir_okay=False, path_type=Path), default=None)
@click.option("--json", "as_json", is_flag=True, help="Print the training's record as one JSON object (for scripts).")
def train_command(run_dir: Path, envelope_file: Path | None, as_json: bool) -> None:
    """Train the next policy of the campaign in RUN_DIR from its dive logs, and report."""
    state = RunState.open(run_dir)
    settings = state.settings
    scenario, envelope = _setup(settings.scenario_file, envelope_file)
    spec = learning_spec(scenario, envelope)

    class _NoFlyer(SilFlyer):
        async def fly(self, *a: Any, **k: Any) -> EpisodeResult:  # pragma: no cover - training never flies
            raise RuntimeError("hil train does not dive")

    from hil.learning.campaign import Campaign, CampaignHooks

    campaign = Campaign(state, spec, _NoFlyer(settings.link, scenario, envelope), CampaignHooks())
    report = run_stoppable(campaign.train_next(), left="the training was dropped, no policy written")
    if report is None:
        raise TrainingFailed(f"{state.trainings[-1]['failed']}; see {run_dir / 'reports'}")
    training = state.trainings[-1]
    if as_json:
        click.echo(json.dumps(training))
        return
    for line in training["episodes_used"]:
        click.echo(f"  {line}")
    click.echo(f"policy {training['iteration']}: {training['policy']} (sha256 {training['policy_hash'][:16]})")
    click.echo(f"  {report.n_transitions} transitions ({report.model_kind} GP), held-out SMSE "
               + ", ".join(f"{k} {v:.3f}" for k, v in report.held_out_smse.items()))
    click.echo(f"  predicted cost {report.predicted_cost:.2f} +/- {report.predicted_cost_std:.2f}, "
               f"breach probability {report.breach_probability:.3f}{' (refused)' if report.refused else ''}")
    compiling = f" (compiling {report.compile_seconds:.1f} s)" if report.compile_seconds else ""
    click.echo(f"  fit {report.fit_seconds:.1f} s, optimisation {report.optimise_seconds:.1f} s{compiling}, "
               f"total {report.total_seconds:.1f} s")
    for check in report.calibration:
        click.echo(f"  held out {check['name']}: predicted {check['predicted']:.2f} +/- {check['predicted_std']:.2f}, "
                   f"flown {check['flown']:.2f} (z {check['z']:+.1f})")
    trouble = {k: v for k, v in report.numerics.items() if v}
    click.echo("  numerics: " + (", ".join(f"{k} {v}" for k, v in trouble.items()) if trouble else "no retries or substitutes"))
