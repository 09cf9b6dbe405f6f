"""Depth control (the paper's second task): the waypoint course at a held depth; the metric is the depth RMSE."""

from __future__ import annotations

from typing import Any

import numpy as np

from hil.control.base import Controller
from hil.control.waypoint_pid import DepthPid
from hil.episode.states import EpisodeResult
from hil.scenario.kinds.base import autopilot, loop
from hil.scenario.kinds.waypoint import WaypointTask
from hil.scenario.types import Scenario

SETTLE_S = 20.0
"""The depth RMSE is measured after the initial descent from the surface, s."""


class DepthTask(WaypointTask):
    """Go to each target in turn while holding ``[guidance].hold_depth_m``."""

    name = "depth"
    required_loops = ("speed", "heading", "pitch", "depth")
    metric = "depth_rmse_m"
    metric_from_s = SETTLE_S
    metric_names = WaypointTask.metric_names + ("depth_rmse_m",)

    def reference_depth_m(self, sc: Scenario) -> float | None:
        """``[guidance].hold_depth_m``."""
        return sc.course.hold_depth_m

    def make_controller(self, sc: Scenario, kind: str, phase: str = "test") -> Controller:
        """The depth PID: the waypoint autopilot with an outer depth loop."""
        return DepthPid(self.make_guidance(sc, phase), autopilot(sc, "speed"), loop(sc, "depth"), sc.dt_s)

    def held_depth_errors(self, sc: Scenario, result: EpisodeResult) -> np.ndarray | None:
        """The filtered depth minus the held depth at each tick after ``SETTLE_S``, m (None: no
        such tick, or no depth to hold)."""
        hold = self.reference_depth_m(sc)
        traj = np.asarray(result.trajectory, dtype=float)
        if hold is None or not traj.size:
            return None
        settled = traj[:, 0] > self.metric_from_s
        return traj[settled, 3] - hold if settled.any() else None

    def metrics(self, sc: Scenario, result: EpisodeResult) -> dict[str, Any]:
        """The waypoint metrics and the RMSE from the held depth after ``SETTLE_S``."""
        out = super().metrics(sc, result)
        err = self.held_depth_errors(sc, result)
        out["depth_rmse_m"] = None if err is None else float(np.sqrt(np.mean(err**2)))
        return out


TASK = DepthTask()
