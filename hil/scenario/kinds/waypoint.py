"""Waypoint tracking (the paper's first task): visit a list of targets; the metric is the arrival time."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.control.base import Controller
from hil.control.waypoint_pid import WaypointPid
from hil.episode.states import EpisodeResult, Outcome
from hil.guidance.waypoint import WaypointGuidance
from hil.scenario._reader import Section
from hil.scenario.kinds.base import TaskKind, autopilot
from hil.scenario.types import Point, Scenario, ScenarioError


@dataclass(frozen=True)
class WaypointCourse:
    """The ``[guidance]`` section: test targets (m), desired surge (m/s), switch/stop radii (m), and
    the depth to hold between targets (m; the depth kind's)."""

    targets_m: tuple[Point, ...]
    desired_surge_m_s: float
    switch_radius_m: float
    stop_radius_m: float
    hold_depth_m: float | None


class WaypointTask(TaskKind):
    """Go to each target in turn; done within the stop radius of the last."""

    name = "waypoint"
    guidance_states = ("e_psi", "e_theta", "e_u", "e_z")
    required_loops = ("speed", "heading", "pitch")
    metric = "arrival_time_s"
    metric_names = ("max_depth_m", "reached_all_targets", "arrival_time_s")

    def read_course(self, top: Section) -> WaypointCourse:
        """The ``[guidance]`` section."""
        sec = top.sub("guidance")
        assert sec is not None
        course = WaypointCourse(
            targets_m=sec.points("targets_m"),
            desired_surge_m_s=sec.num("desired_surge_m_s", positive=True),
            switch_radius_m=sec.num("switch_radius_m", positive=True),
            stop_radius_m=sec.num("stop_radius_m", positive=True),
            hold_depth_m=sec.num("hold_depth_m", None),
        )
        if not course.targets_m:
            raise sec.fail("targets_m", "needs at least one target")
        if course.stop_radius_m > course.switch_radius_m:
            raise sec.fail("stop_radius_m", f"{course.stop_radius_m} exceeds switch_radius_m {course.switch_radius_m}")
        sec.close()
        return course

    def check(self, sc: Scenario) -> None:
        """Targets inside the geofence; a hold depth within the envelope's depth."""
        super().check(sc)
        hold = sc.course.hold_depth_m
        if hold is not None and not 0.0 <= hold <= sc.envelope.max_depth_m:
            raise ScenarioError(f"{sc.source}: [guidance].hold_depth_m {hold} outside 0..max_depth_m")

    def test_targets(self, sc: Scenario) -> tuple[Point, ...]:
        """``[guidance].targets_m``."""
        return tuple(sc.course.targets_m)

    def test_duration_s(self, sc: Scenario) -> float:
        """Until the last target, at most the envelope's episode length."""
        return sc.envelope.max_duration_s

    def make_guidance(self, sc: Scenario, phase: str = "test") -> WaypointGuidance:
        """Waypoint line-of-sight over the phase's targets."""
        c = sc.course
        return WaypointGuidance(sc.targets(phase), c.desired_surge_m_s, c.switch_radius_m, c.stop_radius_m,
                                self.reference_depth_m(sc))

    def make_controller(self, sc: Scenario, kind: str, phase: str = "test") -> Controller:
        """The waypoint PID (speed, heading and pitch loops on the guidance's references)."""
        return WaypointPid(self.make_guidance(sc, phase), autopilot(sc, "speed"), sc.dt_s)

    def metrics(self, sc: Scenario, result: EpisodeResult) -> dict[str, Any]:
        """Deepest point, whether every target was reached, and when."""
        traj = np.asarray(result.trajectory, dtype=float)
        reached = result.outcome is Outcome.COMPLETED
        return {
            "max_depth_m": float(traj[:, 3].max()) if traj.size else None,
            "reached_all_targets": reached,
            "arrival_time_s": float(traj[-1, 0]) if reached and traj.size else None,
        }

    def success(self, metrics: dict[str, Any], result: EpisodeResult, baseline: dict[str, Any] | None) -> bool:
        """Every target reached."""
        return bool(metrics.get("reached_all_targets"))


TASK = WaypointTask()
