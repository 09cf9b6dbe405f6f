"""Build the guidance and the baseline controller of a scenario."""

from __future__ import annotations

from hil.control.autopilot import Autopilot
from hil.control.base import Controller
from hil.control.errors import ControllerConfigError
from hil.control.los_pid import LosAutopilotPid, LosPid
from hil.control.pid import PidGains
from hil.control.waypoint_pid import DepthPid, WaypointPid
from hil.guidance.los import LosPathTracking
from hil.guidance.waypoint import WaypointGuidance
from hil.scenario import Scenario

CONTROLLER_KINDS = {
    "waypoint": ("pid",),
    "depth": ("pid",),
    "path": ("pid", "pid-autopilot"),
}
"""Controller kinds per scenario kind. For ``path``, ``pid`` is the authors' LOS-PID with feed-forward."""


def make_guidance(scenario: Scenario, phase: str = "test") -> WaypointGuidance | LosPathTracking:
    """The scenario's guidance law; ``phase`` picks the test or the training targets.

    Raises:
        ScenarioError: an unknown phase.
    """
    targets = scenario.targets(phase)
    if scenario.kind == "path":
        assert scenario.path is not None and scenario.los is not None
        return LosPathTracking(scenario.path.timed_path(), scenario.los.gains, scenario.los.max_speed_m_s)
    assert scenario.waypoints is not None
    wp = scenario.waypoints
    return WaypointGuidance(
        targets, wp.desired_surge_m_s, wp.switch_radius_m, wp.stop_radius_m,
        wp.hold_depth_m if scenario.kind == "depth" else None,
    )  # fmt: skip


def _loop(scenario: Scenario, name: str) -> PidGains:
    try:
        return scenario.controller.loops[name]
    except KeyError:
        raise ControllerConfigError(f"{scenario.source}: [controller.loops.{name}] is needed") from None


def _autopilot(scenario: Scenario, speed_loop: str) -> Autopilot:
    ctl = scenario.controller
    if "rpm_per_m_s" not in ctl.feedforward:
        raise ControllerConfigError(f"{scenario.source}: [controller.feedforward].rpm_per_m_s is needed")
    return Autopilot(
        _loop(scenario, speed_loop), _loop(scenario, "heading"), _loop(scenario, "pitch"),
        ctl.actuators, ctl.feedforward["rpm_per_m_s"], ctl.feedforward.get("elevator_trim_rad_m2_s2", 0.0),
        ctl.feedforward.get("elevator_trim_depth_m", 1.0),
    )  # fmt: skip


def make_controller(scenario: Scenario, kind: str = "pid", phase: str = "test") -> Controller:
    """The baseline controller of ``scenario`` (fresh state, ready for ``__call__``).

    Args:
        scenario: a loaded scenario.
        kind: see ``CONTROLLER_KINDS``.
        phase: "test" or "train" (which targets the waypoint guidance visits).

    Raises:
        ControllerConfigError: an unknown kind for the scenario, or loops/terms it needs are missing.
    """
    if kind not in CONTROLLER_KINDS[scenario.kind]:
        raise ControllerConfigError(
            f"controller kind {kind!r} not available for a {scenario.kind} scenario "
            f"(choose from {', '.join(CONTROLLER_KINDS[scenario.kind])})"
        )
    guidance = make_guidance(scenario, phase)
    dt = scenario.dt_s
    if isinstance(guidance, LosPathTracking):
        if kind == "pid-autopilot":
            return LosAutopilotPid(guidance, _autopilot(scenario, "autopilot_speed"), dt)
        return LosPid(
            guidance, _loop(scenario, "speed"), _loop(scenario, "elevation"), _loop(scenario, "azimuth"),
            scenario.controller.feedforward, scenario.controller.actuators, dt,
        )  # fmt: skip
    if scenario.kind == "depth":
        return DepthPid(guidance, _autopilot(scenario, "speed"), _loop(scenario, "depth"), dt)
    return WaypointPid(guidance, _autopilot(scenario, "speed"), dt)
