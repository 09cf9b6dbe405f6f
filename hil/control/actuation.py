"""From efforts (thrust, moments) or raw set-points to a valid :class:`ActuatorCommand`.

Documented assumption (the plant's parameter table is expected to hold the same values):

* propeller thrust T = Kt n |n|, n in rev/s, Kt = 4.5e-3 N/(rev/s)^2 (NOTES section 1:
  Kt = -Xuu U_max^2 / n_max^2 with U_max = 2 m/s at 3000 rpm), so n = sqrt(T / Kt);
* fin moments N = Nuudr u^2 delta_r and M = Muuds u^2 delta_s with the paper's table values
  Nuudr = -7.51 N m/rad and Muuds = -7.738 N m/rad (per (m/s)^2).

Why moments and not the fin forces Y = Yuudr u^2 dr, Z = Zuuds u^2 ds: the authors' REMUS.m
adds their LOS-PID "rudder" and "elevator" outputs directly to the yaw moment N and the pitch
moment M (and the "RPM" output to the surge force X). A positive output there turns the nose to
starboard (N > 0) or up (M > 0). Both negative coefficients reproduce that with the firmware's
signs (positive rudder turns to port, positive elevator pitches down). Mapping the yaw output
through Yuudr = +12.12 instead would invert the yaw loop. The lever arm Nuudr / Yuudr = -0.62 m
is the fins' x position, so a force can be converted if ever needed.

At low speed fins do nothing; dividing by u^2 would command full deflection from noise, so u
is floored at ``min_fin_speed_m_s`` in that division.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_iface.limits import MAX_FIN_ANGLE_RAD, MAX_PROPELLER_RPM
from firmware_iface.messages import ActuatorCommand
from hil.control.errors import ControllerConfigError


@dataclass(frozen=True, slots=True)
class ActuatorMap:
    """Effort-to-actuator conversion and saturation.

    Attributes:
        kt_n_per_rps2: propeller thrust coefficient Kt, N/(rev/s)^2.
        n_uudr_nm_per_rad: yaw moment per rudder angle and u^2, N m/(rad (m/s)^2) (< 0).
        m_uuds_nm_per_rad: pitch moment per elevator angle and u^2, N m/(rad (m/s)^2) (< 0).
        min_fin_speed_m_s: floor of u in the fin conversion, m/s.
        fin_limit_rad: fin angle limit applied to every command, rad (<= the protocol's 30 deg).
        max_rpm: propeller limit, rev/min (<= 3000).

    Raises:
        ControllerConfigError: a coefficient with the wrong sign or a limit beyond the protocol.
    """

    kt_n_per_rps2: float = 4.5e-3
    n_uudr_nm_per_rad: float = -7.51
    m_uuds_nm_per_rad: float = -7.738
    min_fin_speed_m_s: float = 0.5
    fin_limit_rad: float = math.radians(20.0)
    max_rpm: float = MAX_PROPELLER_RPM

    def __post_init__(self) -> None:
        if not self.kt_n_per_rps2 > 0.0:
            raise ControllerConfigError("Kt must be > 0")
        if not (self.n_uudr_nm_per_rad < 0.0 and self.m_uuds_nm_per_rad < 0.0):
            raise ControllerConfigError(
                "Nuudr and Muuds must be < 0 (positive rudder turns to port, positive elevator dives)"
            )
        if not self.min_fin_speed_m_s > 0.0:
            raise ControllerConfigError("min_fin_speed_m_s must be > 0")
        if not 0.0 < self.fin_limit_rad <= MAX_FIN_ANGLE_RAD + 1e-12:
            raise ControllerConfigError(
                f"fin limit {self.fin_limit_rad:.4f} rad outside (0, {MAX_FIN_ANGLE_RAD:.4f}]"
            )
        if not 0.0 < self.max_rpm <= MAX_PROPELLER_RPM:
            raise ControllerConfigError(f"max_rpm {self.max_rpm} outside (0, {MAX_PROPELLER_RPM}]")

    def rpm_for_thrust(self, thrust_n: float) -> float:
        """Propeller speed for a forward thrust, rev/min, clipped to [0, max_rpm] (no reverse)."""
        if thrust_n <= 0.0:
            return 0.0
        return min(60.0 * math.sqrt(thrust_n / self.kt_n_per_rps2), self.max_rpm)

    def thrust_for_rpm(self, rpm: float) -> float:
        """Thrust Kt n|n| of a propeller speed (rev/min), N."""
        n = rpm / 60.0
        return self.kt_n_per_rps2 * n * abs(n)

    def rudder_for_yaw_moment(self, yaw_moment_nm: float, u_m_s: float) -> float:
        """Rudder angle producing yaw moment N (positive: nose to starboard), rad, clipped."""
        u = max(u_m_s, self.min_fin_speed_m_s)
        return self.clip_fin(yaw_moment_nm / (self.n_uudr_nm_per_rad * u * u))

    def elevator_for_pitch_moment(self, pitch_moment_nm: float, u_m_s: float) -> float:
        """Elevator angle producing pitch moment M (positive: nose up), rad, clipped."""
        u = max(u_m_s, self.min_fin_speed_m_s)
        return self.clip_fin(pitch_moment_nm / (self.m_uuds_nm_per_rad * u * u))

    def clip_fin(self, angle_rad: float) -> float:
        """Clip a fin angle to +-fin_limit_rad."""
        return min(max(angle_rad, -self.fin_limit_rad), self.fin_limit_rad)

    def command(self, rpm: float, rudder_rad: float, elevator_rad: float, time_s: float = 0.0) -> ActuatorCommand:
        """A command with every value clipped into this map's limits (never raises for finite input)."""
        return ActuatorCommand(
            propeller_rpm=min(max(rpm, 0.0), self.max_rpm),
            rudder_rad=self.clip_fin(rudder_rad),
            elevator_rad=self.clip_fin(elevator_rad),
            time_s=time_s,
        )

    def command_from_efforts(
        self, thrust_n: float, pitch_moment_nm: float, yaw_moment_nm: float, u_m_s: float, time_s: float = 0.0
    ) -> ActuatorCommand:
        """Command for thrust (N), pitch moment M and yaw moment N (N m) at surge u (m/s)."""
        return self.command(
            self.rpm_for_thrust(thrust_n),
            self.rudder_for_yaw_moment(yaw_moment_nm, u_m_s),
            self.elevator_for_pitch_moment(pitch_moment_nm, u_m_s),
            time_s,
        )
