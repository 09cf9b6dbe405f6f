"""Task metrics of the paper's scenarios, computed from an episode's filtered trajectory."""

from __future__ import annotations

from typing import Any

import numpy as np

from hil.episode.states import EpisodeResult, Outcome
from hil.scenario import Scenario


def task_metrics(scenario: Scenario, controller: Any, result: EpisodeResult) -> dict[str, Any]:
    """Arrival time and targets reached (waypoint, depth), position RMSE (path), depth RMSE (depth).

    Trajectory rows are [t, x, y, z, phi, theta, psi, u, v, w, p, q, r] (filtered state).
    """
    traj = np.asarray(result.trajectory, dtype=float)
    out: dict[str, Any] = {"max_depth_m": float(traj[:, 3].max()) if traj.size else None}
    if scenario.kind in ("waypoint", "depth"):
        reached = result.outcome is Outcome.COMPLETED
        out["reached_all_targets"] = reached
        out["arrival_time_s"] = float(traj[-1, 0]) if reached and traj.size else None
        if scenario.kind == "depth" and scenario.waypoints is not None and scenario.waypoints.hold_depth_m is not None:
            z = traj[:, 3]
            settled = traj[:, 0] > 20.0  # after the initial descent
            hold = scenario.waypoints.hold_depth_m
            out["depth_rmse_m"] = float(np.sqrt(np.mean((z[settled] - hold) ** 2))) if settled.any() else None
    elif scenario.kind == "path" and scenario.path is not None:
        path = scenario.path.timed_path()
        ref = np.array([path.position(float(t)) for t in traj[:, 0]])
        err = np.linalg.norm(traj[:, 1:4] - ref, axis=1)
        out["rmse_m"] = float(np.sqrt(np.mean(err**2)))
    return out
