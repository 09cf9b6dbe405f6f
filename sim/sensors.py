"""Sensors with seeded, configurable white noise: pressure depth, AHRS, rates, DVL, position fix.

Noise is specified as a variance per sensor, as the paper does (its runs use 0.005 and 0.001 on
every measured quantity, in the quantity's SI unit squared).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from firmware_iface.angles import wrap_angle
from firmware_iface.messages import Telemetry
from sim.errors import PlantInputError
from sim.faults import FaultSchedule


@dataclass(frozen=True)
class SensorConfig:
    """Noise variances (unit^2) and the position fix period.

    Attributes:
        depth_var: pressure depth, m^2.
        attitude_var: roll, pitch and yaw, rad^2.
        rates_var: p, q, r, (rad/s)^2.
        dvl_var: u, v, w over ground, (m/s)^2.
        position_var: north and east of a position fix, m^2.
        position_period_s: time between position fixes, s (0: a fix in every snapshot).
    """

    depth_var: float = 0.0
    attitude_var: float = 0.0
    rates_var: float = 0.0
    dvl_var: float = 0.0
    position_var: float = 0.0
    position_period_s: float = 0.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise PlantInputError(f"sensor {f.name} must be a finite number >= 0, got {value!r}")

    @classmethod
    def uniform(cls, variance: float, position_period_s: float = 0.0) -> "SensorConfig":
        """The same variance on every measured quantity, as in the paper (e.g. 0.005 or 0.001)."""
        return cls(variance, variance, variance, variance, variance, position_period_s)


@dataclass(frozen=True)
class TrueState:
    """What the sensors look at: eta (NED m, rad), body velocity over ground nu (m/s, rad/s), actuators."""

    time_s: float
    eta: tuple[float, float, float, float, float, float]
    nu: tuple[float, float, float, float, float, float]
    actuators: tuple[float, float, float]


class SensorSuite:
    """Turns the true state into a :class:`Telemetry` snapshot with noise and sensor faults."""

    def __init__(self, config: SensorConfig, rng: np.random.Generator, faults: FaultSchedule) -> None:
        self.config = config
        self._rng = rng
        self._faults = faults
        self._frozen: dict[str, tuple[float, ...]] = {}
        self._next_fix_s = 0.0

    def reset(self) -> None:
        """Forget frozen readings and the fix schedule."""
        self._frozen.clear()
        self._next_fix_s = 0.0

    def _reading(
        self, sensor: str, t: float, values: tuple[float, ...], variance: float, noise: list[float]
    ) -> tuple[float, ...] | None:
        if variance:
            sigma = math.sqrt(variance)
            reading = tuple(v + sigma * n for v, n in zip(values, noise))
        else:
            reading = values
        faults = self._faults
        if not faults.faults:
            return reading
        bias = faults.find("offset", sensor, t)
        if bias is not None and bias.value is not None:
            reading = tuple(v + bias.value for v in reading)
        if faults.find("dropout", sensor, t):
            return None
        if faults.find("nan", sensor, t):
            return tuple(math.nan for _ in values)
        if faults.find("freeze", sensor, t):
            return self._frozen.setdefault(sensor, reading)
        self._frozen[sensor] = reading
        return reading

    def measure(self, truth: TrueState) -> Telemetry:
        """One snapshot of every sensor at ``truth.time_s``."""
        cfg, t = self.config, truth.time_s
        x, y, z, phi, theta, psi = truth.eta
        u, v, w, p, q, r = truth.nu
        # One draw for every sensor, taken even when a sensor is faulted or no fix is due, so the
        # random stream (and so every other reading) is the same with and without faults.
        noise = self._rng.standard_normal(12).tolist()
        depth = self._reading("depth", t, (z,), cfg.depth_var, noise[0:1])
        att = self._reading("attitude", t, (phi, theta, psi), cfg.attitude_var, noise[1:4])
        rates = self._reading("rates", t, (p, q, r), cfg.rates_var, noise[4:7])
        dvl = self._reading("dvl", t, (u, v, w), cfg.dvl_var, noise[7:10])
        fix = None
        if t + 1e-9 >= self._next_fix_s:
            fix = self._reading("position", t, (x, y), cfg.position_var, noise[10:12])
            self._next_fix_s = t + cfg.position_period_s
        act = self._reading("actuators", t, truth.actuators, 0.0, [])
        return Telemetry(
            time_s=t,
            depth_m=depth[0] if depth else None,
            roll_rad=att[0] if att else None,
            pitch_rad=att[1] if att else None,
            yaw_rad=wrap_angle(att[2]) if att and math.isfinite(att[2]) else (att[2] if att else None),
            p_rad_s=rates[0] if rates else None,
            q_rad_s=rates[1] if rates else None,
            r_rad_s=rates[2] if rates else None,
            u_m_s=dvl[0] if dvl else None,
            v_m_s=dvl[1] if dvl else None,
            w_m_s=dvl[2] if dvl else None,
            north_m=fix[0] if fix else None,
            east_m=fix[1] if fix else None,
            propeller_rpm=act[0] if act else None,
            rudder_rad=act[1] if act else None,
            elevator_rad=act[2] if act else None,
        )

