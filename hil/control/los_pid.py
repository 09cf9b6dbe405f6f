"""Baselines for LOS path tracking: the authors' LOS-PID with feed-forward, and a fin-angle autopilot.

The authors' LOS-PID (MATLAB/LOSPID.m of ArizaWilmerUTAS/Path-Following) computes a surge
force and pitch and yaw moments (their REMUS.m adds them to X, M and N):

    thrust = thrust_vr v r + thrust_wq w q + thrust_gain PID_speed(e_mu)
    M      = pitch_uw u w + pitch_sin_theta sin(theta) + pitch_q q + pitch_gain PID_elev(e_upsilon)
    N      = yaw_uv u v + yaw_r r + yaw_gain PID_azimuth(e_chi)

each PID and each total clipped to the loop's limits. Positive M is nose-up and positive N is
nose-to-starboard, matching e_upsilon > 0 (climb) and e_chi > 0 (turn right). The efforts are
turned into rpm and fin angles by :class:`~hil.control.actuation.ActuatorMap`. As in their
code the derivative acts on the error (wrapped for e_chi).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from firmware_iface.messages import ActuatorCommand
from hil.control.actuation import ActuatorMap
from hil.control.errors import ControllerConfigError
from hil.control.guided import AutopilotController, GuidedController
from hil.control.pid import Pid, PidGains
from hil.guidance.los import LosPathTracking, LosReference
from hil.navstate import NavState

FEEDFORWARD_TERMS = (
    "thrust_vr", "thrust_wq", "thrust_gain",
    "pitch_uw", "pitch_sin_theta", "pitch_q", "pitch_gain",
    "yaw_uv", "yaw_r", "yaw_gain",
)  # fmt: skip


def _clip(value: float, gains: PidGains) -> float:
    return min(max(value, gains.out_min), gains.out_max)


def _reference_internals(ref: LosReference) -> dict[str, float]:
    names = ("w", "x_e", "y_e", "z_e", "chi_d", "upsilon_d", "u_d", "chi", "upsilon", "e_chi", "e_upsilon", "e_mu")
    out = {name: float(getattr(ref, name)) for name in names}
    out.update({"p_d.x": ref.path_point[0], "p_d.y": ref.path_point[1], "p_d.z": ref.path_point[2]})
    return out


class _PathTracking:
    """Mixin of the path-tracking baselines: they have no completion of their own."""

    @property
    def done(self) -> bool:
        """Never: the episode ends at the path's duration."""
        return False


class LosPid(_PathTracking, GuidedController[LosPathTracking]):
    """The authors' LOS-PID: LOS path tracking, PIDs with feed-forward on force and moments.

    Args:
        guidance: LOS path tracking on the timed path.
        speed, elevation, azimuth: loop gains (N per m/s; N m per rad).
        feedforward: the coefficients named in ``FEEDFORWARD_TERMS``.
        actuators: effort-to-actuator map.
        nominal_dt_s: step on the first call, s.

    Raises:
        ControllerConfigError: a feed-forward coefficient is missing or unknown.
    """

    def __init__(
        self,
        guidance: LosPathTracking,
        speed: PidGains,
        elevation: PidGains,
        azimuth: PidGains,
        feedforward: Mapping[str, float],
        actuators: ActuatorMap,
        nominal_dt_s: float,
    ) -> None:
        missing = [k for k in FEEDFORWARD_TERMS if k not in feedforward]
        if missing:
            raise ControllerConfigError(f"LOS-PID feed-forward needs {', '.join(missing)}")
        self.ff = {k: float(feedforward[k]) for k in FEEDFORWARD_TERMS}
        super().__init__(guidance, nominal_dt_s)
        self.speed, self.elevation, self.azimuth = Pid(speed), Pid(elevation), Pid(azimuth, angular=True)
        self.actuators = actuators

    def _reset_loops(self) -> None:
        for loop in (self.speed, self.elevation, self.azimuth):
            loop.reset()

    def __call__(self, t: float, state: NavState) -> ActuatorCommand:
        """Command at time t (s)."""
        dt = self.clock.step(t)
        ref = self.guidance.update(t, state)
        ff, s = self.ff, state
        thrust = _clip(
            ff["thrust_vr"] * s.v * s.r + ff["thrust_wq"] * s.w * s.q
            + ff["thrust_gain"] * self.speed.update(ref.e_mu, dt),
            self.speed.gains,
        )  # fmt: skip
        pitch_moment = _clip(
            ff["pitch_uw"] * s.u * s.w + ff["pitch_sin_theta"] * math.sin(s.theta) + ff["pitch_q"] * s.q
            + ff["pitch_gain"] * self.elevation.update(ref.e_upsilon, dt),
            self.elevation.gains,
        )  # fmt: skip
        yaw_moment = _clip(
            ff["yaw_uv"] * s.u * s.v + ff["yaw_r"] * s.r + ff["yaw_gain"] * self.azimuth.update(ref.e_chi, dt),
            self.azimuth.gains,
        )
        cmd = self.actuators.command_from_efforts(thrust, pitch_moment, yaw_moment, s.u, time_s=t)
        self._internals = {
            **_reference_internals(ref),
            "thrust_n": thrust,
            "pitch_moment_nm": pitch_moment,
            "yaw_moment_nm": yaw_moment,
        }
        for name, loop in (("speed", self.speed), ("elevation", self.elevation), ("azimuth", self.azimuth)):
            self._internals.update({f"{name}.{k}": v for k, v in loop.last.items()})
        return cmd


class LosAutopilotPid(_PathTracking, AutopilotController[LosPathTracking]):
    """LOS path tracking with fin-angle autopilots on psi_d = chi_d - beta and theta_d = upsilon_d + alpha.

    Plant-agnostic alternative to :class:`LosPid`: no model coefficients, same loops as the
    waypoint baseline.

    Args:
        guidance: LOS path tracking on the timed path.
        autopilot: the speed/heading/pitch loops.
        nominal_dt_s: step on the first call, s.
    """

    def __call__(self, t: float, state: NavState) -> ActuatorCommand:
        """Command at time t (s)."""
        dt = self.clock.step(t)
        ref = self.guidance.update(t, state)
        cmd = self.autopilot.command(t, dt, state, ref.u_d, ref.psi_d, ref.theta_d)
        self._internals = {**_reference_internals(ref), **self.autopilot.last}
        return cmd
