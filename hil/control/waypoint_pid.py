"""Baselines for the waypoint-tracking and depth-control scenarios."""

from __future__ import annotations

from firmware_iface.messages import ActuatorCommand
from hil.control.autopilot import Autopilot
from hil.control.guided import AutopilotController
from hil.control.pid import Pid, PidGains
from hil.guidance.waypoint import WaypointGuidance, WaypointReference
from hil.navstate import NavState


def _reference_internals(ref: WaypointReference) -> dict[str, float]:
    return {
        "target_index": float(ref.index),
        "distance_m": ref.distance_m,
        "z_d": ref.z_d,
        "e_z": ref.e_z,
        "done": float(ref.done),
    }


class WaypointPid(AutopilotController[WaypointGuidance]):
    """Waypoint PID: speed, azimuth and elevation loops on the waypoint guidance's references.

    Once the guidance is done the command is neutral (propeller off, fins centred).

    Args:
        guidance: the target sequence.
        autopilot: the speed/heading/pitch loops.
        nominal_dt_s: step used on the first call, s.
    """

    @property
    def done(self) -> bool:
        """True once within the stop radius of the last target."""
        return self.guidance.done

    def __call__(self, t: float, state: NavState) -> ActuatorCommand:
        """Command at time t (s)."""
        dt = self.clock.step(t)
        ref = self.guidance.update(t, state)
        if ref.done:
            self._internals = _reference_internals(ref)
            return ActuatorCommand.neutral(t)
        cmd = self.autopilot.command(t, dt, state, ref.u_d, ref.psi_d, self._theta_d(ref, state, dt))
        self._internals = {**_reference_internals(ref), **self.autopilot.last}
        return cmd

    def _theta_d(self, ref: WaypointReference, state: NavState, dt: float) -> float:
        return ref.theta_d


class DepthPid(WaypointPid):
    """Depth control: heading to the target, depth loop cascaded into the pitch reference.

    theta_d = -PID_depth(z_d - z): a positive depth error (too shallow) asks for nose down.
    z_d is the guidance's hold depth (or the target's depth without one).

    Args:
        guidance, autopilot, nominal_dt_s: as :class:`WaypointPid`.
        depth: outer loop gains, rad of pitch per m of depth error; the output limits bound theta_d.
    """

    def __init__(
        self, guidance: WaypointGuidance, autopilot: Autopilot, depth: PidGains, nominal_dt_s: float
    ) -> None:
        super().__init__(guidance, autopilot, nominal_dt_s)
        self.depth = Pid(depth)

    def _reset_loops(self) -> None:
        super()._reset_loops()
        self.depth.reset()

    def _theta_d(self, ref: WaypointReference, state: NavState, dt: float) -> float:
        z_dot = state.velocity_ned()[2]
        return -self.depth.update(ref.e_z, dt, rate=z_dot)

    def __call__(self, t: float, state: NavState) -> ActuatorCommand:
        """Command at time t (s)."""
        cmd = super().__call__(t, state)
        self._internals.update({f"depth.{k}": v for k, v in self.depth.last.items()})
        return cmd
