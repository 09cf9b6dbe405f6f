"""The navigation state the filter produces and controllers and the envelope act on.

Fossen's notation: eta = [x, y, z, phi, theta, psi] (NED earth frame, z down, m and rad) and
nu = [u, v, w, p, q, r] (body frame, m/s and rad/s), origin at the centre of buoyancy.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

_FIELDS = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")


@dataclass(frozen=True, slots=True)
class NavState:
    """Pose and body velocity of the vehicle.

    Attributes:
        x, y, z: position in NED, m (z positive down).
        phi, theta, psi: roll, pitch (positive nose-up), yaw (positive clockwise seen from above), rad.
        u, v, w: body velocity (surge, sway, heave), m/s.
        p, q, r: body angular rates, rad/s.
    """

    x: float
    y: float
    z: float
    phi: float
    theta: float
    psi: float
    u: float
    v: float
    w: float
    p: float
    q: float
    r: float

    FIELDS = _FIELDS

    @classmethod
    def from_array(cls, a: ArrayLike) -> NavState:
        """Build from a 12-vector ordered as eta then nu (the ``to_array`` order).

        Raises:
            ValueError: the array does not hold exactly 12 values.
        """
        arr = np.asarray(a, dtype=float).reshape(-1)
        if arr.shape != (12,):
            raise ValueError(f"NavState needs 12 values (eta, nu), got shape {np.shape(a)}")
        return cls(*(float(v) for v in arr))

    @classmethod
    def from_eta_nu(cls, eta: ArrayLike, nu: ArrayLike) -> NavState:
        """Build from eta = [x, y, z, phi, theta, psi] and nu = [u, v, w, p, q, r]."""
        return cls.from_array(np.concatenate([np.ravel(eta), np.ravel(nu)]))

    def to_array(self) -> NDArray[np.float64]:
        """The 12-vector [x, y, z, phi, theta, psi, u, v, w, p, q, r]."""
        return np.array(astuple(self), dtype=float)

    @property
    def eta(self) -> NDArray[np.float64]:
        """Pose [x, y, z, phi, theta, psi], m and rad."""
        return np.array([self.x, self.y, self.z, self.phi, self.theta, self.psi])

    @property
    def nu(self) -> NDArray[np.float64]:
        """Body velocity [u, v, w, p, q, r], m/s and rad/s."""
        return np.array([self.u, self.v, self.w, self.p, self.q, self.r])

    @property
    def position(self) -> NDArray[np.float64]:
        """[x, y, z] in NED, m."""
        return np.array([self.x, self.y, self.z])

    def velocity_ned(self) -> tuple[float, float, float]:
        """Earth-frame velocity [x_dot, y_dot, z_dot] = R(Theta) [u, v, w], m/s (Fossen eq. 2.18)."""
        cf, sf = math.cos(self.phi), math.sin(self.phi)
        ct, st = math.cos(self.theta), math.sin(self.theta)
        cp, sp = math.cos(self.psi), math.sin(self.psi)
        u, v, w = self.u, self.v, self.w
        xd = cp * ct * u + (cp * st * sf - sp * cf) * v + (sp * sf + cp * cf * st) * w
        yd = sp * ct * u + (cp * cf + sf * st * sp) * v + (st * sp * cf - cp * sf) * w
        zd = -st * u + ct * sf * v + ct * cf * w
        return xd, yd, zd

    def euler_rates(self) -> tuple[float, float, float]:
        """[phi_dot, theta_dot, psi_dot] = T(Theta) [p, q, r], rad/s (singular at theta = +-90 deg)."""
        cf, sf = math.cos(self.phi), math.sin(self.phi)
        ct, tt = math.cos(self.theta), math.tan(self.theta)
        p, q, r = self.p, self.q, self.r
        return p + sf * tt * q + cf * tt * r, cf * q - sf * r, (sf * q + cf * r) / ct

    @property
    def speed(self) -> float:
        """Speed through water |[u, v, w]|, m/s."""
        return math.sqrt(self.u * self.u + self.v * self.v + self.w * self.w)

    def is_finite(self) -> bool:
        """True when every field is a finite number."""
        return all(math.isfinite(v) for v in astuple(self))
