"""A task kind: what one kind of scenario adds to the common sections, and everything that differs by kind.

A kind reads its own part of the scenario file (its course: targets, a path), checks it against
the envelope, builds its guidance law and baseline controllers, measures a dive (its task metrics)
and says whether a learned policy succeeded. Everything else (start, training, envelope, policy,
controller gains) is common and read by :mod:`hil.scenario.loader`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

from hil.control.autopilot import Autopilot
from hil.control.base import Controller
from hil.control.errors import ControllerConfigError
from hil.control.pid import PidGains
from hil.episode.states import EpisodeResult
from hil.guidance.base import Guidance
from hil.scenario._reader import Section
from hil.scenario.types import Point, Scenario, ScenarioError


class TaskKind(ABC):
    """One kind of scenario. Subclasses set the class attributes and implement the methods.

    Attributes:
        name: the ``[scenario] kind`` that selects it.
        guidance_states: the error names its guidance provides (``Reference.errors``), which a
            ``[policy] state`` may name.
        required_loops: the ``[controller.loops]`` its baseline controllers need.
        controllers: the baseline controllers it builds (``hil dive --controller``); the first is the
            baseline a campaign compares with.
        metric: the task metric a campaign ranks policies by (lower is better).
        metric_from_s: the metric scores a dive from this time on, s (0: all of it); the policy
            search counts a training rollout's cost from there too (``LearningSpec.cost_from``).
        metric_names: every key :meth:`metrics` returns.
        uses_targets: ``[training] targets_m`` is required (the training course is a target list).
    """

    name: ClassVar[str]
    guidance_states: ClassVar[tuple[str, ...]]
    required_loops: ClassVar[tuple[str, ...]]
    controllers: ClassVar[tuple[str, ...]] = ("pid",)
    metric: ClassVar[str]
    metric_from_s: ClassVar[float] = 0.0
    metric_names: ClassVar[tuple[str, ...]]
    uses_targets: ClassVar[bool] = True

    @abstractmethod
    def read_course(self, top: Section) -> Any:
        """Read the kind's own sections of the file (each closed when read) into its course."""

    def check(self, sc: Scenario) -> None:
        """Check the course against the envelope (targets inside the geofence...).

        Raises:
            ScenarioError: an inconsistent value.
        """
        for where, points in (("[guidance].targets_m", sc.targets("test")), ("[training].targets_m", sc.targets("train"))):
            for p in points:
                if not sc.envelope.contains(p) or p[2] > sc.envelope.max_depth_m:
                    raise ScenarioError(f"{sc.source}: {where}: target {list(p)} lies outside the geofence or below max_depth_m")

    def test_targets(self, sc: Scenario) -> tuple[Point, ...]:
        """The test course's targets (none for a kind without targets)."""
        return ()

    @abstractmethod
    def test_duration_s(self, sc: Scenario) -> float:
        """Planned length of a dive on the test course, s."""

    @abstractmethod
    def make_guidance(self, sc: Scenario, phase: str = "test") -> Guidance:
        """The guidance law on the ``phase`` ("test" or "train") course."""

    def make_policy_guidance(self, sc: Scenario, phase: str = "test") -> Guidance:
        """The guidance law whose errors a learned policy's state holds, on the ``phase`` course: by
        default the baselines' own (:meth:`make_guidance`)."""
        return self.make_guidance(sc, phase)

    @abstractmethod
    def make_controller(self, sc: Scenario, kind: str, phase: str = "test") -> Controller:
        """The baseline controller ``kind`` (one of :attr:`controllers`), fresh, on the ``phase`` course."""

    @abstractmethod
    def metrics(self, sc: Scenario, result: EpisodeResult) -> dict[str, Any]:
        """Task metrics of a dive (keys :attr:`metric_names`), from its filtered trajectory.

        Trajectory rows are [t, x, y, z, phi, theta, psi, u, v, w, p, q, r].
        """

    @abstractmethod
    def success(self, metrics: dict[str, Any], result: EpisodeResult, baseline: dict[str, Any] | None) -> bool:
        """True when a policy's test dive (its ``metrics``) is a usable controller; ``baseline``: the
        PID baseline's metrics on the same course."""

    def reference_depth_m(self, sc: Scenario) -> float | None:
        """The depth the task holds, where ``e_z`` is measured from it (None: no depth to hold)."""
        return None


def loop(sc: Scenario, name: str) -> PidGains:
    """The scenario's PID loop ``name``.

    Raises:
        ControllerConfigError: the scenario has no such loop.
    """
    try:
        return sc.controller.loops[name]
    except KeyError:
        raise ControllerConfigError(f"{sc.source}: [controller.loops.{name}] is needed") from None


def autopilot(sc: Scenario, speed_loop: str) -> Autopilot:
    """The speed/heading/pitch autopilot of the scenario's gains, with ``speed_loop`` for speed.

    Raises:
        ControllerConfigError: a missing loop or feed-forward term.
    """
    ctl = sc.controller
    if "rpm_per_m_s" not in ctl.feedforward:
        raise ControllerConfigError(f"{sc.source}: [controller.feedforward].rpm_per_m_s is needed")
    return Autopilot(
        loop(sc, speed_loop), loop(sc, "heading"), loop(sc, "pitch"),
        ctl.actuators, ctl.feedforward["rpm_per_m_s"], ctl.feedforward.get("elevator_trim_rad_m2_s2", 0.0),
        ctl.feedforward.get("elevator_trim_depth_m", 1.0),
    )  # fmt: skip
