"""Propeller and fin servos: commanded and actual values kept apart, with lags and limits.

Actuators are stepped once per integrator step and held constant within it (zero-order hold),
so the right-hand side in :mod:`sim.dynamics` sees them as inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sim.params import VehicleParams

RPM_TO_RPS = 1.0 / 60.0


@dataclass
class Propeller:
    """First-order propeller speed lag with limits; thrust and torque as in the paper's eq. 7.3.

    Thrust T = Kt |n| n (N) and reaction torque Q = -Kq |n| n (N m) with n in rev/s. The ESC is
    unidirectional, so speed stays in 0..max_rpm.
    """

    max_rpm: float
    time_constant_s: float
    kt: float
    kq: float
    rpm: float = 0.0
    command_rpm: float = 0.0
    stuck: bool = False

    @classmethod
    def from_params(cls, params: VehicleParams) -> "Propeller":
        """Build from the ``[propeller]`` section."""
        return cls(
            max_rpm=params["propeller.max_rpm"],
            time_constant_s=params["propeller.time_constant"],
            kt=params["propeller.Kt"],
            kq=params["propeller.Kq"],
        )

    def command(self, rpm: float) -> None:
        """Set the speed set-point, rev/min (clamped to 0..max_rpm)."""
        self.command_rpm = min(max(rpm, 0.0), self.max_rpm)

    def step(self, dt: float) -> None:
        """Move the actual speed towards the set-point over ``dt`` s (exact first-order lag)."""
        if self.stuck:
            return
        self.rpm += (1.0 - math.exp(-dt / self.time_constant_s)) * (self.command_rpm - self.rpm)

    def thrust_torque(self) -> tuple[float, float]:
        """(thrust N forward, reaction roll torque N m) at the actual speed."""
        n = self.rpm * RPM_TO_RPS
        nn = n * abs(n)
        return self.kt * nn, -self.kq * nn


@dataclass
class FinServo:
    """A fin pair on one servo: first-order lag, slew-rate limit and angle limit, rad."""

    max_angle_rad: float
    time_constant_s: float
    max_rate_rad_s: float
    angle_rad: float = 0.0
    command_rad: float = 0.0
    stuck: bool = False

    @classmethod
    def from_params(cls, params: VehicleParams) -> "FinServo":
        """Build from the ``[fins]`` section."""
        return cls(
            max_angle_rad=params["fins.max_angle"],
            time_constant_s=params["fins.time_constant"],
            max_rate_rad_s=params["fins.max_rate"],
        )

    def command(self, angle_rad: float) -> None:
        """Set the angle set-point, rad (saturated at the mechanical limit)."""
        self.command_rad = min(max(angle_rad, -self.max_angle_rad), self.max_angle_rad)

    def step(self, dt: float) -> None:
        """Move the actual angle towards the set-point over ``dt`` s."""
        if self.stuck:
            return
        change = (1.0 - math.exp(-dt / self.time_constant_s)) * (self.command_rad - self.angle_rad)
        limit = self.max_rate_rad_s * dt
        self.angle_rad += min(max(change, -limit), limit)
