"""Parametrised 3D paths p_p(w) and the time ramps w(t) that turn them into path-tracking references.

The paper's helix (NOTES section 3): X = 60 cos(0.02618 w), Y = 60 sin(0.02618 w),
Z = 2 + 2 w / 200, with the authors' ramp w(t) = 0.6 t (their MATLAB ``Yramp = m * time``).
The virtual point then moves at |p_p'(w)| w_dot = 60 * 0.02618 * 0.6 = 0.94 m/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from hil.guidance.errors import GuidanceError

Vec3 = NDArray[np.float64]


class Path(Protocol):
    """A regular curve p_p(w) in NED, m, with its derivatives with respect to w."""

    def position(self, w: float) -> Vec3:
        """p_p(w), m."""
        ...

    def tangent(self, w: float) -> Vec3:
        """p_p'(w) = dp_p/dw, m per unit w (never zero for a regular path)."""
        ...

    def curvature_vector(self, w: float) -> Vec3:
        """p_p''(w), m per unit w^2."""
        ...


@dataclass(frozen=True, slots=True)
class Helix:
    """x = xc + R cos(omega w), y = yc + R sin(omega w), z = z0 + dz_dw w.

    Attributes:
        radius_m: R, m.
        omega_rad: angle per unit of w, rad (paper: 0.02618, i.e. 1.5 deg).
        z0_m: depth at w = 0, m.
        dz_dw_m: depth gained per unit of w, m (paper: 2/200 = 0.01).
        center_m: (xc, yc), m.
    """

    radius_m: float = 60.0
    omega_rad: float = 0.02618
    z0_m: float = 2.0
    dz_dw_m: float = 0.01
    center_m: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.radius_m <= 0.0 or self.omega_rad == 0.0:
            raise GuidanceError("a helix needs radius > 0 and omega != 0")

    def position(self, w: float) -> Vec3:
        a = self.omega_rad * w
        return np.array(
            [
                self.center_m[0] + self.radius_m * math.cos(a),
                self.center_m[1] + self.radius_m * math.sin(a),
                self.z0_m + self.dz_dw_m * w,
            ]
        )

    def tangent(self, w: float) -> Vec3:
        a = self.omega_rad * w
        k = self.radius_m * self.omega_rad
        return np.array([-k * math.sin(a), k * math.cos(a), self.dz_dw_m])

    def curvature_vector(self, w: float) -> Vec3:
        a = self.omega_rad * w
        k = self.radius_m * self.omega_rad**2
        return np.array([-k * math.cos(a), -k * math.sin(a), 0.0])


@dataclass(frozen=True, slots=True)
class StraightLine:
    """p_p(w) = origin + w * direction (direction not normalised: w's unit is |direction| m).

    Raises:
        GuidanceError: a zero direction.
    """

    origin_m: tuple[float, float, float]
    direction: tuple[float, float, float]

    def __post_init__(self) -> None:
        if math.hypot(*self.direction) == 0.0:
            raise GuidanceError("a straight line needs a non-zero direction")

    def position(self, w: float) -> Vec3:
        return np.asarray(self.origin_m, dtype=float) + w * np.asarray(self.direction, dtype=float)

    def tangent(self, w: float) -> Vec3:
        return np.asarray(self.direction, dtype=float)

    def curvature_vector(self, w: float) -> Vec3:
        return np.zeros(3)


@dataclass(frozen=True, slots=True)
class LinearRamp:
    """w(t) = w0 + slope t: the authors' ``w_ramp(t)``, slope in units of w per second."""

    slope_per_s: float = 0.6
    w0: float = 0.0

    def w(self, t: float) -> float:
        """Path parameter at time t (s)."""
        return self.w0 + self.slope_per_s * t

    def w_dot(self, t: float) -> float:
        """dw/dt, 1/s."""
        return self.slope_per_s


@dataclass(frozen=True, slots=True)
class TimedPath:
    """A path with a time law: the virtual point of path tracking, p_d(t) = p_p(w(t))."""

    path: Path
    ramp: LinearRamp

    def parameter(self, t: float) -> float:
        """w(t)."""
        return self.ramp.w(t)

    def position(self, t: float) -> Vec3:
        """p_d(t), m."""
        return self.path.position(self.ramp.w(t))

    def velocity(self, t: float) -> Vec3:
        """dp_d/dt = p_p'(w) w_dot, m/s."""
        return self.path.tangent(self.ramp.w(t)) * self.ramp.w_dot(t)

    def acceleration(self, t: float) -> Vec3:
        """d^2 p_d/dt^2 = p_p''(w) w_dot^2 (the ramp has no w_ddot), m/s^2."""
        return self.path.curvature_vector(self.ramp.w(t)) * self.ramp.w_dot(t) ** 2


def paper_helix() -> TimedPath:
    """The paper's helix with the authors' ramp w = 0.6 t."""
    return TimedPath(Helix(), LinearRamp(0.6))
