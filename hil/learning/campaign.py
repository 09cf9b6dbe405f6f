"""A learning campaign: exploration dives, then train -> (confirm) -> dive -> test, resumable.

Everything that touches a vehicle goes through a :class:`Flyer`, which the CLI builds (embedded
SIL plant or a real link); this module only decides what to fly and keeps the record.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from hil.control.base import Controller
from hil.episode.states import EpisodeResult
from hil.errors import OperatorDeclined
from hil.learning.controllers import (
    ExploreController,
    PerturbedBaselineController,
    PerturbedPolicyController,
    PolicyController,
)
from hil.learning.dataset import (
    EpisodeData,
    episode_data,
    flown_cost,
    measurement_noise,
    training_data,
)
from hil.learning.runstate import (
    RunState,
    best_flown,
    dumps,
    training_of,
    warm_start_iteration,
)
from hil.learning.spec import LearningSpec
from hil.learning.train import (
    HeldOutDive,
    TrainReport,
    load_hyper,
    load_params,
    save_hyper,
    save_params,
    train_policy,
)
from hil.pilco.errors import NumericalError
from hil.pilco.policy_file import load_policy, save_policy

EXPLORATION = ("random", "pid-perturbed")
"""Controller kinds of the exploration dives that open a campaign (``--explore``)."""

HELD_OUT_DIVES = 3
"""The latest policy dives each training predicts without their transitions (its calibration check)."""


def dive_seed(campaign_seed: int, index: int, phase: str = "train") -> int:
    """The SIL seed (noise and start draw) of a campaign's dive: learning dive ``index`` (phase
    "train"), its test course (phase "test"), or the PID baseline (phase "pid", any index)."""
    offset = {"train": index, "test": 500 + index, "pid": 999}[phase]
    return campaign_seed * 1000 + offset


def training_seed(campaign_seed: int, iteration: int) -> int:
    """The seed of a campaign's training ``iteration``: its GP fit (the inducing points' draw) and
    policy search, so that the training can be rebuilt from the run directory."""
    return campaign_seed * 100 + iteration


class Flyer(Protocol):
    """Flies one dive and logs it; built by the CLI for the embedded plant or a real link."""

    field: bool
    """True for a real vehicle (dives need the operator's confirmation)."""

    async def fly(self, controller: Controller, *, duration_s: float, log_path: Path, seed: int,
                  metadata: dict[str, Any]) -> EpisodeResult:
        """Run one episode with ``controller`` for ``duration_s`` s, logging to ``log_path``."""
        ...

    async def watch_health(self, stop: asyncio.Event, log_path: Path) -> None:
        """While the vehicle sits disarmed (training), log the link's health until ``stop`` is set."""
        ...


@dataclass
class CampaignHooks:
    """What the CLI shows: called with plain dicts so the display can be anything."""

    on_episode: Callable[[dict[str, Any]], None] = lambda row: None
    on_stage: Callable[[str], None] = lambda text: None
    confirm: Callable[[str], bool] = lambda prompt: True


def _or_latest(path: Path) -> Path:
    """``path`` (``kind-NNN.npz``) if it exists, else the latest file of its kind: a training that
    failed numerically wrote none of its own."""
    if path.exists():
        return path
    older = sorted(path.parent.glob(f"{path.stem.split('-')[0]}-*.npz"))
    return older[-1] if older else path


class Campaign:
    """One scenario's campaign in a run directory (resumes from what ``campaign.json`` records)."""

    def __init__(self, state: RunState, spec: LearningSpec, flyer: Flyer, hooks: CampaignHooks) -> None:
        self.state, self.spec, self.flyer, self.hooks = state, spec, flyer, hooks
        self.settings = state.settings
        self.recipe = state.settings.recipe
        self.task = spec.scenario.task
        self.metric = self.task.metric

    # ----- the loop -------------------------------------------------------------------------------
    async def run(self) -> dict[str, Any]:
        """Fly and train until ``max_episodes`` learning dives or the first success (``stop_on_success``)."""
        s = self.settings
        if self.state.pid is None:
            await self._pid_baseline()
        while sum(e["controller"] in EXPLORATION for e in self.state.episodes) < s.random_episodes:
            await self._explore(self.recipe.exploration)
        while len(self.state.episodes) < s.episodes:
            if s.stop_on_success and self.first_success() is not None:
                break
            await self._iterate()
        return self.summary()

    def _confirm(self, what: str) -> None:
        """In the field, ask the operator before arming (``--yes`` skips it)."""
        if self.flyer.field and not self.settings.yes and not self.hooks.confirm(f"{what} Arm and dive?"):
            raise OperatorDeclined(f"the operator declined: {what}; the vehicle stays disarmed. "
                                   "Re-run the same command to resume.")

    async def _pid_baseline(self) -> None:
        self._confirm("PID baseline on the test course.")
        self.hooks.on_stage("PID baseline on the test course")
        ctrl = self.spec.scenario.make_controller(self.task.controllers[0])
        path = self.state.path("tests", "pid.mcap")
        result = await self._fly(ctrl, "test", path, seed=dive_seed(self.settings.seed, 0, "pid"), label="pid")
        metrics = self.spec.scenario.metrics(result)
        self.state.pid = {"log": str(path.relative_to(self.state.root)), "aborted": result.abort is not None,
                          "outcome": result.outcome.value, **metrics}
        self.state.save()

    async def _explore(self, how: str = "random") -> None:
        """One exploration dive on the training course: random actuation, or the PID perturbed."""
        index = len(self.state.episodes)
        seed = dive_seed(self.settings.seed, index)
        duration = f"{self.spec.scenario.training.duration_s:g} s"
        if how == "pid":
            what, kind = f"the PID baseline with random perturbations for {duration}", "pid-perturbed"
            baseline = self.spec.scenario.make_controller(self.task.controllers[0], "train")
            ctrl: Controller = PerturbedBaselineController(self.spec, baseline, seed)
        else:
            what, kind = f"random actuation for {duration}", "random"
            ctrl = ExploreController(self.spec, seed=seed)
        self._confirm(f"Dive {index}: {what}.")
        self.hooks.on_stage(f"episode {index}: {what}")
        path = self.state.path("episodes", f"{index:03d}-{kind}.mcap")
        result = await self._fly(ctrl, "train", path, seed=seed, label=kind)
        self._record(index, kind, path, result, None, None, None)

    async def _explore_instead(self) -> None:
        """The dive in place of a refused policy: around the best policy that flew, else random."""
        best = best_flown(self.state.episodes, self.state.trainings) if self.recipe.on_refusal == "perturb" else None
        if best is None or best.get("aborted"):
            await self._explore(self.recipe.exploration)
            return
        index = len(self.state.episodes)
        training = training_of(self.state.trainings, best["policy_hash"])
        self._confirm(f"Dive {index}: policy {best['policy_hash'][:12]} (the best so far) with random perturbations "
                      f"for {self.spec.scenario.training.duration_s:g} s.")
        self.hooks.on_stage(f"episode {index}: policy {training['iteration']} perturbed")
        seed = dive_seed(self.settings.seed, index)
        ctrl = PerturbedPolicyController(self.spec, load_policy(self.state.root / training["policy"]),
                                         best["policy_hash"], seed=seed)
        path = self.state.path("episodes", f"{index:03d}-perturbed.mcap")
        result = await self._fly(ctrl, "train", path, seed=seed, label="perturbed", policy_hash=best["policy_hash"])
        flown = {"policy_hash": best["policy_hash"], "predicted_cost": None, "breach_probability": None, "total_seconds": None}
        self._record(index, "perturbed", path, result, flown, None, None)

    async def _iterate(self) -> None:
        index = len(self.state.episodes)
        trainings = self.state.trainings
        report = None
        if not trainings or trainings[-1].get("consumed"):
            report = await self._train(len(trainings) + 1)
        # else: resumed after a training, before its dive: fly what was trained
        training = self.state.trainings[-1]
        if training["refused"]:
            why = training.get("failed") or f"predicted breach {training['breach_probability']:.3f}"
            self.hooks.on_stage(f"policy {training['iteration']} refused ({why}): exploring instead")
            await self._explore_instead()
            training["consumed"] = True
            self.state.save()
            return
        policy_path = self.state.root / training["policy"]
        policy = load_policy(policy_path)
        policy_hash = training["policy_hash"]
        self._confirm(f"Dive {index} with policy {policy_hash[:12]}: predicted cost {training['predicted_cost']:.2f}, "
                      f"breach probability {training['breach_probability']:.3f}, then its test course.")
        self.hooks.on_stage(f"episode {index}: policy {training['iteration']}")
        path = self.state.path("episodes", f"{index:03d}-policy.mcap")
        result = await self._fly(PolicyController(self.spec, policy, policy_hash, "train"), "train", path,
                                 seed=dive_seed(self.settings.seed, index), label="policy", policy_hash=policy_hash,
                                 predicted_cost=training["predicted_cost"])
        test_path = self.state.path("tests", f"{index:03d}-policy.mcap")
        test_ctrl = PolicyController(self.spec, policy, policy_hash, "test")
        test = await self._fly(test_ctrl, "test", test_path, seed=dive_seed(self.settings.seed, index, "test"),
                               label="policy-test", policy_hash=policy_hash)
        metrics = self.spec.scenario.metrics(test)
        metrics["success"] = self.task.success(metrics, test, self.state.pid)
        metrics["test_log"] = str(test_path.relative_to(self.state.root))
        metrics["test_aborted"] = test.abort is not None
        training["consumed"] = True
        self._record(index, "policy", path, result, training, metrics, report)

    async def train_next(self) -> TrainReport | None:
        """Train the next policy from every learning dive in the run (``hil train``); None when the
        training failed numerically (its report says why)."""
        return await self._train(len(self.state.trainings) + 1)

    async def _train(self, iteration: int) -> TrainReport | None:
        self.hooks.on_stage(f"training policy {iteration}")
        td = training_data(self.state.root, self.spec)
        data, infos = td.transitions, td.infos
        held_out = self._held_out(td.dives)
        # The PID baseline past one training horizon: the regime the test flies after the learning
        # dive's window, which a rollout from the start alone never scores.
        cruise = td.cruise if self.recipe.cruise_start else None
        start_from = warm_start_iteration(self.state.episodes, self.state.trainings, self.recipe.warm_start, iteration)
        previous = _or_latest(self.state.root / "policies" / f"params-{start_from:03d}.npz")
        previous_gp = _or_latest(self.state.root / "policies" / f"gp-{iteration - 1:03d}.npz")
        used = [f"{i.path.name}: {i.note}" for i in infos]
        imitate = None
        if self.recipe.policy_init == "pid" and not previous.exists() and td.pid_head is not None:
            # The first policy starts from a linear fit of the PID baseline's commands at the start
            # of its dive (the same transitions the model learns from), not from a random draw.
            pid_x, pid_u, _ = td.pid_head
            imitate = (pid_x, pid_u)
        stop = asyncio.Event()
        watcher = asyncio.create_task(self.flyer.watch_health(stop, self.state.path("link-health.jsonl")))
        try:
            learner, report = await asyncio.to_thread(
                train_policy, self.spec, data, td.starts, self.recipe, seed=training_seed(self.settings.seed, iteration),
                previous_params=load_params(previous) if previous.exists() else None,
                previous_hyper=load_hyper(previous_gp) if previous_gp.exists() else None,
                obs_noise=measurement_noise(infos) if self.recipe.policy_noise else None, imitate=imitate,
                held_out=held_out, cruise=cruise,
            )  # fmt: skip
        except NumericalError as exc:
            # A numerical failure loses nothing: it is recorded as a refused training (no policy),
            # the campaign explores instead, and the next training starts from the last good files.
            note = f"training failed numerically, no policy: {type(exc).__name__}: {exc}"
            self.hooks.on_stage(note)
            doc = {"iteration": iteration, "policy": None, "policy_hash": None, "refused": True, "failed": note,
                   "predicted_cost": None, "breach_probability": None, "total_seconds": None,
                   "episodes_used": used, "warm_start_from": None}
            self.state.path("reports", f"train-{iteration:03d}.json").write_text(dumps(doc))
            self.state.trainings.append(doc)
            self.state.save()
            return None
        finally:
            stop.set()
            await watcher
        policy_path = self.state.path("policies", f"policy-{iteration:03d}.json")
        policy_hash = save_policy(policy_path, learner.numpy_policy({"scenario": self.spec.scenario.name,
                                                                      "iteration": iteration, "state": list(self.spec.state_names),
                                                                      "actions": list(self.spec.actions.names)}))
        save_params(self.state.path("policies", f"params-{iteration:03d}.npz"), learner.params)
        if learner.model is not None:
            save_hyper(self.state.path("policies", f"gp-{iteration:03d}.npz"), learner.model.hyper)
        doc = {"iteration": iteration, "policy": str(policy_path.relative_to(self.state.root)), "policy_hash": policy_hash,
               "episodes_used": used,
               "warm_start_from": int(previous.stem.split("-")[1]) if previous.exists() else None, **report.as_dict()}
        self.state.path("reports", f"train-{iteration:03d}.json").write_text(dumps(doc))
        self.state.trainings.append(doc)
        self.state.save()
        return report

    def _held_out(self, infos: list[EpisodeData]) -> tuple[HeldOutDive, ...]:
        """The last HELD_OUT_DIVES learning dives a policy flew, for the calibration check: their
        rows in the training data (the learning dives come first, in log order) and the policy."""
        rows_of, start = {}, 0
        for info in infos:
            rows_of[info.path.name] = (np.arange(start, start + info.transitions), info)
            start += info.transitions
        iteration_of = {t["policy_hash"]: t["iteration"] for t in self.state.trainings if t.get("policy_hash")}
        dives = []
        for ep in self.state.episodes:
            if ep.get("controller") != "policy":  # exploration, or a policy flown with perturbations
                continue
            name = Path(ep["log"]).name
            params = self.state.root / "policies" / f"params-{iteration_of.get(ep.get('policy_hash'), -1):03d}.npz"
            if name not in rows_of or ep.get("cost") is None or not params.exists():
                continue
            rows, info = rows_of[name]
            if len(rows) and len(info.states):
                dives.append((name, rows, params, info.states[0], float(ep["cost"])))
        # only the dives kept have their policy read
        return tuple(HeldOutDive(name, rows, load_params(params), start_state, cost)
                     for name, rows, params, start_state, cost in dives[-HELD_OUT_DIVES:])

    async def _fly(self, controller: Controller, phase: str, path: Path, *, seed: int, label: str,
                   policy_hash: str | None = None, predicted_cost: float | None = None) -> EpisodeResult:
        duration = self.spec.scenario.duration_s(phase)
        meta = {"scenario": self.spec.scenario.name, "controller": label, "phase": phase, "policy_hash": policy_hash,
                "campaign_seed": self.settings.seed, "seed": seed, "predicted_cost": predicted_cost,
                "horizon": self.spec.horizon}
        return await self.flyer.fly(controller, duration_s=duration, log_path=path, seed=seed, metadata=meta)

    def _record(self, index: int, kind: str, path: Path, result: EpisodeResult, training: dict[str, Any] | None,
                metrics: dict[str, Any] | None, report: TrainReport | None) -> None:
        data = episode_data(path, self.spec, smooth=False)  # the real cost: what the navigation filter saw
        cost = flown_cost(data, self.spec, aborted=result.abort is not None)
        row: dict[str, Any] = {
            "index": index, "controller": kind, "log": str(path.relative_to(self.state.root)),
            "cost": cost, "ticks": result.ticks, "aborted": result.abort is not None,
            "abort_limit": result.abort.limit if result.abort else None,
            "envelope_events": len(result.events), "transitions": data.transitions,
            "policy_hash": training["policy_hash"] if training else None,
            "predicted_cost": training["predicted_cost"] if training else None,
            "breach_probability": training["breach_probability"] if training else None,
            "train_seconds": training["total_seconds"] if training else None,
            **{k: (metrics or {}).get(k) for k in self.task.metric_names},  # None for a dive off the test course
        }
        if metrics:
            row.update({k: v for k, v in metrics.items() if k not in row})
        self.state.episodes.append(row)
        self.state.save()
        self.hooks.on_episode(row)

    # ----- results --------------------------------------------------------------------------------
    def first_success(self) -> int | None:
        """Index of the first learning dive whose policy passed the test course."""
        for e in self.state.episodes:
            if e.get("success"):
                return int(e["index"])
        return None

    def summary(self) -> dict[str, Any]:
        """``summary.json``: scenario, seed, episodes, first_success_episode, pid, paper, best."""
        policy_rows = [e for e in self.state.episodes if e["controller"] == "policy" and e.get(self.metric) is not None]
        # Every task metric (arrival time, RMSE) is better when lower; a test the envelope cut short
        # has a metric over its first seconds only, so any completed test ranks before it.
        best = min(policy_rows, key=lambda e: (bool(e.get("test_aborted")), e[self.metric])) if policy_rows else None
        successes = [e for e in policy_rows if e.get("success")]
        keep = min(successes, key=lambda e: e[self.metric]) if successes else best
        if keep is not None:
            # the policy to fly from here on: the best test, not the last training's
            keep = {**keep, "policy": training_of(self.state.trainings, keep["policy_hash"])["policy"]}
        return {
            "scenario": self.spec.scenario.name,
            "seed": self.settings.seed,
            "metric": self.metric,
            "episodes": self.state.episodes,
            "first_success_episode": self.first_success(),
            "pid": self.state.pid,
            "pilco_best": keep,
            "paper": self.spec.scenario.paper.as_dict(self.metric),
        }

