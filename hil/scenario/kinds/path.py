"""3D path tracking (the paper's third task): LOS guidance along a timed helix; the metric is the position RMSE."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.control.base import Controller
from hil.control.los_pid import LosAutopilotPid, LosPid
from hil.episode.states import EpisodeResult
from hil.guidance.errors import GuidanceError
from hil.guidance.los import LosGains, LosPathTracking, path_angles, path_errors
from hil.guidance.paths import Helix, LinearRamp, TimedPath
from hil.scenario._reader import Section
from hil.scenario.kinds.base import TaskKind, autopilot, loop
from hil.scenario.types import Scenario, ScenarioError


@dataclass(frozen=True)
class PathCourse:
    """The ``[path]`` and ``[los]`` sections: a helix with a linear ramp w(t) over ``duration_s`` (s),
    the LOS gains, the cap on the desired speed (m/s), and the LOS gains of a learned policy's state
    (``[los.policy]``, each key defaulting to ``[los]``'s; the LOS-PID always flies ``gains``)."""

    helix: Helix
    ramp: LinearRamp
    duration_s: float
    gains: LosGains
    max_speed_m_s: float
    policy_gains: LosGains | None = None

    def timed_path(self) -> TimedPath:
        """The helix with its time law."""
        return TimedPath(self.helix, self.ramp)

    def track_errors(self, t_s: Any, positions: Any) -> np.ndarray:
        """(n, 3) along-, cross- and vertical-track errors of ``positions`` (n, 3) at times ``t_s``
        (n,) from the moving path point, in the path's frame there (``path_errors``), m."""
        path = self.timed_path()
        return np.array([path_errors(p, path.position(float(t)), *path_angles(path.velocity(float(t))))
                         for t, p in zip(t_s, positions)]).reshape(-1, 3)


class PathTask(TaskKind):
    """Track a point moving along the path; no targets, the dive runs the path's duration."""

    name = "path"
    guidance_states = ("e_mu", "e_upsilon", "e_chi", "e_psi", "e_theta", "x_e", "y_e", "z_e")
    required_loops = ("speed", "elevation", "azimuth")
    controllers = ("pid", "pid-autopilot")
    metric = "rmse_m"
    metric_names = ("max_depth_m", "rmse_m")
    uses_targets = False

    def read_course(self, top: Section) -> PathCourse:
        """The ``[path]`` (a helix) and ``[los]`` sections."""
        sec, los = top.sub("path"), top.sub("los")
        assert sec is not None and los is not None
        try:
            sec.text("type", choices=("helix",))
            helix = Helix(
                radius_m=sec.num("radius_m", positive=True), omega_rad=sec.num("omega_rad"),
                z0_m=sec.num("z0_m"), dz_dw_m=sec.num("dz_dw_m"),
                center_m=sec.vector("center_m", 2, default=[0.0, 0.0]),  # type: ignore[arg-type]
            )  # fmt: skip
            ramp = LinearRamp(sec.num("ramp_slope_per_s", positive=True), sec.num("w0", 0.0))
            gains = _read_gains(los)
            learner = los.sub("policy", required=False)
            policy_gains = None if learner is None else _read_gains(learner, gains)
            course = PathCourse(helix, ramp, sec.num("duration_s", positive=True), gains,
                                los.num("max_speed_m_s", positive=True), policy_gains)
        except GuidanceError as exc:
            raise ScenarioError(f"{sec.source}: [path]/[los]: {exc}") from exc
        sec.close()
        los.close()
        if learner is not None:
            learner.close()
        return course

    def check(self, sc: Scenario) -> None:
        """The path's duration within the envelope's episode length."""
        if sc.course.duration_s > sc.envelope.max_duration_s:
            raise ScenarioError(f"{sc.source}: [path].duration_s exceeds [envelope].max_duration_s")

    def test_duration_s(self, sc: Scenario) -> float:
        """``[path].duration_s``."""
        return float(sc.course.duration_s)

    def make_guidance(self, sc: Scenario, phase: str = "test") -> LosPathTracking:
        """LOS path tracking (the same path for training and test: the training dive is its start)."""
        c = sc.course
        return LosPathTracking(c.timed_path(), c.gains, c.max_speed_m_s)

    def make_policy_guidance(self, sc: Scenario, phase: str = "test") -> LosPathTracking:
        """LOS path tracking with ``[los.policy]``'s gains, where the file has them."""
        c = sc.course
        return LosPathTracking(c.timed_path(), c.policy_gains or c.gains, c.max_speed_m_s)

    def make_controller(self, sc: Scenario, kind: str, phase: str = "test") -> Controller:
        """``pid``: the authors' LOS-PID with feed-forward; ``pid-autopilot``: LOS on the waypoint autopilot."""
        guidance = self.make_guidance(sc, phase)
        if kind == "pid-autopilot":
            return LosAutopilotPid(guidance, autopilot(sc, "autopilot_speed"), sc.dt_s)
        return LosPid(guidance, loop(sc, "speed"), loop(sc, "elevation"), loop(sc, "azimuth"),
                      sc.controller.feedforward, sc.controller.actuators, sc.dt_s)

    def metrics(self, sc: Scenario, result: EpisodeResult) -> dict[str, Any]:
        """Deepest point, the RMSE of the position from the moving path point, and its along-,
        cross- and vertical-track parts (in the path's frame at that point; their squares sum to
        the RMSE's)."""
        traj = np.asarray(result.trajectory, dtype=float)
        out: dict[str, Any] = {"max_depth_m": float(traj[:, 3].max()) if traj.size else None, "rmse_m": None}
        if traj.size:
            parts = sc.course.track_errors(traj[:, 0], traj[:, 1:4])
            out["rmse_m"] = float(np.sqrt(np.mean(np.sum(parts**2, axis=1))))
            for name, col in zip(("along", "cross", "vertical"), parts.T):
                out[f"{name}_rmse_m"] = float(np.sqrt(np.mean(col**2)))
        return out

    def success(self, metrics: dict[str, Any], result: EpisodeResult, baseline: dict[str, Any] | None) -> bool:
        """A full run (no abort) no worse than the PID's."""
        rmse, pid_rmse = metrics.get("rmse_m"), (baseline or {}).get("rmse_m")
        return result.abort is None and rmse is not None and pid_rmse is not None and rmse <= pid_rmse


def _read_gains(sec: Section, base: LosGains | None = None) -> LosGains:
    """LOS gains from ``sec``; a key it lacks is ``base``'s (required without one)."""
    def num(key: str, **bound: Any) -> float:
        return sec.num(key, **bound) if base is None else sec.num(key, getattr(base, key), **bound)

    return LosGains(
        k_x=num("k_x", lo=0.0), k_y=num("k_y", lo=0.0), k_z=num("k_z", lo=0.0),
        delta_y_m=num("delta_y_m", positive=True), delta_z_m=num("delta_z_m", positive=True),
        steering=sec.text("steering", base.steering if base else "atan", choices=("atan", "tanh")),
    )  # fmt: skip


TASK = PathTask()
