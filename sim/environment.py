"""The vehicle's surroundings: the free surface and the ocean current."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.errors import PlantInputError


def submerged_fraction(z: float, radius: float) -> float:
    """Fraction of the hull's circular section under water when the centre of buoyancy is at depth z.

    The hull is a circle of ``radius`` (m) centred at depth ``z`` (m, positive down; the surface
    is z = 0). Pitch is ignored: a simple emergence model, enough to make a positively buoyant
    hull float at the surface instead of flying out of the water. Returns 1 when fully submerged.
    """
    if z >= radius:
        return 1.0
    if z <= -radius:
        return 0.0
    h = z + radius  # submerged height of the section, 0..2R
    a = radius - h
    segment = radius * radius * math.acos(a / radius) - a * math.sqrt(max(0.0, 2.0 * radius * h - h * h))
    return segment / (math.pi * radius * radius)


@dataclass(frozen=True)
class CurrentConfig:
    """Ocean current in the horizontal NED plane.

    Attributes:
        speed_m_s: mean current speed, m/s (>= 0).
        direction_rad: direction the current flows *towards*, rad from north (clockwise).
        speed_sigma_m_s: stationary std of the slow speed variation, m/s (0: constant).
        direction_sigma_rad: stationary std of the slow direction variation, rad (0: constant).
        time_constant_s: correlation time of the variations (first-order Gauss-Markov), s.
    """

    speed_m_s: float = 0.0
    direction_rad: float = 0.0
    speed_sigma_m_s: float = 0.0
    direction_sigma_rad: float = 0.0
    time_constant_s: float = 300.0

    def __post_init__(self) -> None:
        for name in ("speed_m_s", "direction_rad", "speed_sigma_m_s", "direction_sigma_rad", "time_constant_s"):
            if not math.isfinite(getattr(self, name)):
                raise PlantInputError(f"current {name} must be finite")
        if self.speed_m_s < 0 or self.speed_sigma_m_s < 0 or self.direction_sigma_rad < 0:
            raise PlantInputError("current speed and standard deviations must be >= 0")
        if self.time_constant_s <= 0:
            raise PlantInputError("current time_constant_s must be positive")


class Current:
    """A constant, or slowly varying (Gauss-Markov in speed and direction), irrotational current."""

    def __init__(self, config: CurrentConfig | None = None, rng: np.random.Generator | None = None) -> None:
        self.config = config or CurrentConfig()
        self._rng = rng if rng is not None else np.random.default_rng(0)
        self._d_speed = 0.0
        self._d_dir = 0.0

    def velocity_ned(self) -> tuple[float, float, float]:
        """Current velocity in NED, m/s (no vertical component)."""
        speed = max(0.0, self.config.speed_m_s + self._d_speed)
        direction = self.config.direction_rad + self._d_dir
        return (speed * math.cos(direction), speed * math.sin(direction), 0.0)

    def advance(self, dt: float) -> None:
        """Move the slow variations on by ``dt`` s (exact discretisation of the Gauss-Markov process)."""
        cfg = self.config
        if cfg.speed_sigma_m_s == 0.0 and cfg.direction_sigma_rad == 0.0:
            return
        a = math.exp(-dt / cfg.time_constant_s)
        k = math.sqrt(1.0 - a * a)
        self._d_speed = a * self._d_speed + k * cfg.speed_sigma_m_s * float(self._rng.standard_normal())
        self._d_dir = a * self._d_dir + k * cfg.direction_sigma_rad * float(self._rng.standard_normal())
