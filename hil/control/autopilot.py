"""Speed, heading and pitch loops on fin angles: the inner loops every fin-angle baseline shares.

Signs (firmware_iface.messages): positive rudder turns the nose to port (psi decreases) and
positive elevator pitches the nose down, so rudder = -PID(e_psi) and elevator = -PID(e_theta)
with positive gains. The derivative terms use the measured Euler rates (psi_dot, theta_dot from
p, q, r), which neither kick on set-point steps nor amplify position noise.
"""

from __future__ import annotations

from firmware_iface.messages import ActuatorCommand
from hil.control.actuation import ActuatorMap
from hil.control.pid import Pid, PidGains
from firmware_iface.angles import wrap_angle
from hil.navstate import NavState


class Autopilot:
    """Tracks (u_d, psi_d, theta_d) with propeller rpm, rudder and elevator.

    Args:
        speed, heading, pitch: loop gains (rpm per m/s; rad of fin per rad of error).
        actuators: limits and clipping.
        rpm_per_m_s: speed feed-forward, rpm = rpm_per_m_s u_d + PID(e_u).
        elevator_trim_rad_m2_s2: elevator trim feed-forward c, elevator = c / max(u, u_d)^2 - PID(e_theta).
            A positively buoyant hull needs a steady nose-up elevator (c < 0) whose size grows as
            fin lift falls with u^2; the feed-forward spares the integrator from rebuilding it
            after every speed change. u is floored at u_d because below the cruise speed (the
            start, at the surface) the full c / u^2 would pitch the nose up when the vehicle
            must dive, and a nose-up hull at the surface may not recover.
        trim_depth_m: the trim fades in linearly from the surface to this depth, m. At the
            surface the hull is partly emerged, the buoyancy surplus it compensates is gone, and
            a nose-up trim there cancels the dive command and lets the (statically unstable)
            pitch diverge nose-up (seen on the SIL plant from a surface start).
    """

    def __init__(
        self,
        speed: PidGains,
        heading: PidGains,
        pitch: PidGains,
        actuators: ActuatorMap,
        rpm_per_m_s: float,
        elevator_trim_rad_m2_s2: float = 0.0,
        trim_depth_m: float = 1.0,
    ) -> None:
        self.speed = Pid(speed)
        self.heading = Pid(heading, angular=True)
        self.pitch = Pid(pitch)
        self.actuators = actuators
        self.rpm_per_m_s = float(rpm_per_m_s)
        self.elevator_trim = float(elevator_trim_rad_m2_s2)
        self.trim_depth_m = max(float(trim_depth_m), 1e-6)
        self.last: dict[str, float] = {}

    def reset(self) -> None:
        """Zero every loop."""
        for loop in (self.speed, self.heading, self.pitch):
            loop.reset()
        self.last = {}

    def command(
        self, t: float, dt: float, state: NavState, u_d: float, psi_d: float, theta_d: float
    ) -> ActuatorCommand:
        """One step at time t (s), step dt (s), towards u_d (m/s), psi_d and theta_d (rad)."""
        _, theta_dot, psi_dot = state.euler_rates()
        e_u = u_d - state.u
        e_psi = wrap_angle(psi_d - state.psi)
        e_theta = theta_d - state.theta
        rpm = self.speed.update(e_u, dt, feedforward=self.rpm_per_m_s * u_d)
        rudder = -self.heading.update(e_psi, dt, rate=psi_dot)
        u_fin = max(state.u, u_d, self.actuators.min_fin_speed_m_s)
        fade = min(max(state.z / self.trim_depth_m, 0.0), 1.0)
        trim = fade * self.elevator_trim / (u_fin * u_fin)
        # The trim enters as the PID's feed-forward (sign flipped with it) so anti-windup sees it.
        elevator = -self.pitch.update(e_theta, dt, rate=theta_dot, feedforward=-trim)
        cmd = self.actuators.command(rpm, rudder, elevator, time_s=t)
        self.last = {"u_d": u_d, "psi_d": psi_d, "theta_d": theta_d, "e_u": e_u, "e_psi": e_psi, "e_theta": e_theta}
        for name, loop in (("speed", self.speed), ("heading", self.heading), ("pitch", self.pitch)):
            self.last.update({f"{name}.{k}": v for k, v in loop.last.items()})
        return cmd
