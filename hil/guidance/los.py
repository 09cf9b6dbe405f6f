"""3D line-of-sight guidance of Breivik & Fossen (2009) in the form of Xiang et al. (2017).

Path-tangential frame {F}: R_F = Rz(psi_p) Ry(theta_p), with psi_p = atan2(y', x') and
theta_p = atan2(-z', sqrt(x'^2 + y'^2)) (positive when the path climbs). The tracking error
eps = [x_e, y_e, z_e] = R_F^T (p - p_p) holds the along-, cross- and vertical-track errors.

Steering (paper eq. 7.13): psi_r = atan(-k_y y_e / Delta_y), theta_r = atan(k_z z_e / Delta_z).
The desired velocity direction in {F} is Rz(psi_r) Ry(theta_r) e_1, so in NED it is
R_F Rz(psi_r) Ry(theta_r) e_1 = [g, f, -sin(upsilon_d)] with (NOTES section 2, re-derived and
checked against the composed rotations in tests/guidance/test_los.py):

    upsilon_d = asin(s(th_p) c(psi_r) c(th_r) + c(th_p) s(th_r))
    chi_d     = atan2(f, g)
    f =  c(psi_p) s(psi_r) c(th_r) - s(psi_p) s(th_p) s(th_r) + s(psi_p) c(th_p) c(psi_r) c(th_r)
    g = -s(psi_p) s(psi_r) c(th_r) - c(psi_p) s(th_p) s(th_r) + c(psi_p) c(th_p) c(psi_r) c(th_r)

The paper's eq. 7.14 drops s(th_r) from upsilon_d and writes c(psi_p) for c(psi_r) in f and g.
Virtual point speed (eq. 7.12): U_p = U c(psi_r) c(th_r) + k_x x_e. For path tracking the
point's speed is prescribed by the time law and the law is solved for the vehicle's speed,
U_d = (U_p - k_x x_e) / (c(psi_r) c(th_r)), as the authors' MATLAB does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from firmware_iface.angles import wrap_angle
from hil.guidance.angles import course_angles, direction_angles, flow_angles
from hil.guidance.errors import GuidanceError
from hil.guidance.paths import Path, TimedPath
from hil.navstate import NavState

Vector = Sequence[float] | NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class LosGains:
    """Gains of the 3D LOS law.

    Attributes:
        k_x: along-track gain of the virtual point's speed law, 1/s.
        k_y, k_z: cross- and vertical-track gains (dimensionless).
        delta_y_m, delta_z_m: look-ahead distances, m.
        steering: ``"atan"`` (the paper) or ``"tanh"`` (the authors' MATLAB).
    """

    k_x: float = 0.001
    k_y: float = 1.0
    k_z: float = 1.0
    delta_y_m: float = 150.0
    delta_z_m: float = 150.0
    steering: str = "atan"

    def __post_init__(self) -> None:
        if self.delta_y_m <= 0.0 or self.delta_z_m <= 0.0:
            raise GuidanceError("LOS look-ahead distances must be > 0")
        if min(self.k_x, self.k_y, self.k_z) < 0.0:
            raise GuidanceError("LOS gains must be >= 0")
        if self.steering not in ("atan", "tanh"):
            raise GuidanceError(f"LOS steering must be 'atan' or 'tanh', got {self.steering!r}")


def path_angles(tangent: Vector) -> tuple[float, float]:
    """psi_p = atan2(y', x') and theta_p = atan2(-z', |(x', y')|) of a path tangent, rad."""
    return direction_angles(float(tangent[0]), float(tangent[1]), float(tangent[2]))


def path_errors(
    position: Vector, path_point: Vector, psi_p: float, theta_p: float
) -> tuple[float, float, float]:
    """Along-, cross- and vertical-track errors [x_e, y_e, z_e] = R_F^T (p - p_p), m.

    y_e > 0: vehicle to the right (starboard) of the path direction; z_e > 0: below it.
    """
    dx, dy, dz = (float(position[i]) - float(path_point[i]) for i in range(3))
    cp, sp = math.cos(psi_p), math.sin(psi_p)
    ct, st = math.cos(theta_p), math.sin(theta_p)
    x_e = cp * ct * dx + sp * ct * dy - st * dz
    y_e = -sp * dx + cp * dy
    z_e = cp * st * dx + sp * st * dy + ct * dz
    return x_e, y_e, z_e


def steering_angles(y_e: float, z_e: float, gains: LosGains) -> tuple[float, float]:
    """Relative steering angles psi_r (azimuth) and theta_r (elevation) in {F}, rad."""
    squash = math.atan if gains.steering == "atan" else math.tanh
    return squash(-gains.k_y * y_e / gains.delta_y_m), squash(gains.k_z * z_e / gains.delta_z_m)


def desired_course(psi_p: float, theta_p: float, psi_r: float, theta_r: float) -> tuple[float, float]:
    """Exact desired azimuth chi_d (in (-pi, pi]) and elevation upsilon_d, rad (module docstring)."""
    cpp, spp = math.cos(psi_p), math.sin(psi_p)
    ctp, stp = math.cos(theta_p), math.sin(theta_p)
    cpr, spr = math.cos(psi_r), math.sin(psi_r)
    ctr, str_ = math.cos(theta_r), math.sin(theta_r)
    f = cpp * spr * ctr - spp * stp * str_ + spp * ctp * cpr * ctr
    g = -spp * spr * ctr - cpp * stp * str_ + cpp * ctp * cpr * ctr
    s_ups = stp * cpr * ctr + ctp * str_
    return wrap_angle(math.atan2(f, g)), math.asin(max(-1.0, min(1.0, s_ups)))


def virtual_point_speed(speed_m_s: float, psi_r: float, theta_r: float, x_e: float, k_x: float) -> float:
    """U_p = U cos(psi_r) cos(theta_r) + k_x x_e, m/s (paper eq. 7.12)."""
    return speed_m_s * math.cos(psi_r) * math.cos(theta_r) + k_x * x_e


def tracking_speed(point_speed_m_s: float, psi_r: float, theta_r: float, x_e: float, k_x: float) -> float:
    """Vehicle speed that makes the point's prescribed speed satisfy eq. 7.12, m/s (unclipped)."""
    return (point_speed_m_s - k_x * x_e) / (math.cos(psi_r) * math.cos(theta_r))


@dataclass(frozen=True, slots=True)
class LosReference:
    """The LOS law's output at one instant.

    Attributes:
        t: time, s; w: path parameter; path_point: p_p(w), m.
        x_e, y_e, z_e: along-, cross-, vertical-track errors, m.
        psi_p, theta_p: path angles; psi_r, theta_r: steering angles, rad.
        chi_d, upsilon_d: desired course and flight-path elevation, rad.
        u_d: desired speed, m/s (clipped to [0, max speed]).
        psi_d, theta_d: autopilot references chi_d - beta and upsilon_d + alpha, rad.
        chi, upsilon: the vehicle's course and elevation of its velocity, rad.
        e_chi: wrap(chi_d - chi); e_upsilon: upsilon_d - upsilon, rad; e_mu: u_d - u, m/s.
        e_psi: wrap(psi_d - psi); e_theta: theta_d - theta, rad.
    """

    t: float
    w: float
    path_point: tuple[float, float, float]
    x_e: float
    y_e: float
    z_e: float
    psi_p: float
    theta_p: float
    psi_r: float
    theta_r: float
    chi_d: float
    upsilon_d: float
    u_d: float
    psi_d: float
    theta_d: float
    chi: float
    upsilon: float
    e_chi: float
    e_upsilon: float
    e_mu: float
    e_psi: float
    e_theta: float

    def errors(self) -> dict[str, float]:
        """The policy-state errors by name: the LOS angle and speed errors (``e_mu``, ``e_upsilon``,
        ``e_chi``, ``e_psi``, ``e_theta``) and the position from the path point in its frame
        (``x_e``, ``y_e``, ``z_e``), what the path task's metric measures."""
        return {
            "e_mu": self.e_mu,
            "e_upsilon": self.e_upsilon,
            "e_chi": self.e_chi,
            "e_psi": self.e_psi,
            "e_theta": self.e_theta,
            "x_e": self.x_e,
            "y_e": self.y_e,
            "z_e": self.z_e,
        }


def _reference(
    t: float,
    w: float,
    point: np.ndarray,
    tangent: np.ndarray,
    state: NavState,
    gains: LosGains,
    speed_law: Callable[[float, float, float], float],
) -> LosReference:
    """Evaluate the law; ``speed_law(psi_r, theta_r, x_e)`` gives u_d."""
    psi_p, theta_p = path_angles(tangent)
    x_e, y_e, z_e = path_errors((state.x, state.y, state.z), point, psi_p, theta_p)
    psi_r, theta_r = steering_angles(y_e, z_e, gains)
    u_d = speed_law(psi_r, theta_r, x_e)
    chi_d, upsilon_d = desired_course(psi_p, theta_p, psi_r, theta_r)
    chi, upsilon = course_angles(state)
    beta, alpha = flow_angles(state)
    psi_d = wrap_angle(chi_d - beta)
    theta_d = upsilon_d + alpha
    return LosReference(
        t=t, w=w, path_point=(float(point[0]), float(point[1]), float(point[2])),
        x_e=x_e, y_e=y_e, z_e=z_e, psi_p=psi_p, theta_p=theta_p, psi_r=psi_r, theta_r=theta_r,
        chi_d=chi_d, upsilon_d=upsilon_d, u_d=u_d, psi_d=psi_d, theta_d=theta_d,
        chi=chi, upsilon=upsilon,
        e_chi=wrap_angle(chi_d - chi), e_upsilon=upsilon_d - upsilon, e_mu=u_d - state.u,
        e_psi=wrap_angle(psi_d - state.psi), e_theta=theta_d - state.theta,
    )  # fmt: skip


class LosPathTracking:
    """Path tracking: the virtual point runs on a time law, the LOS law gives angles and speed.

    Pure in t and state (no memory), so ``reset`` does nothing; it exists for the common shape.

    Args:
        timed_path: path and ramp w(t).
        gains: LOS gains.
        max_speed_m_s: cap of the desired speed, m/s (the authors: 2.5).
    """

    def __init__(self, timed_path: TimedPath, gains: LosGains, max_speed_m_s: float = 2.5) -> None:
        if max_speed_m_s <= 0.0:
            raise GuidanceError("max speed must be > 0")
        self.timed_path = timed_path
        self.gains = gains
        self.max_speed_m_s = float(max_speed_m_s)

    done = False
    """Path tracking never finishes: the episode runs its planned duration."""

    def reset(self) -> None:
        """Nothing to reset (the reference depends only on t and the state)."""

    def update(self, t: float, state: NavState) -> LosReference:
        """LOS reference at time ``t`` (s) for ``state``."""
        w = self.timed_path.parameter(t)
        point = self.timed_path.position(t)
        velocity = self.timed_path.velocity(t)
        tangent = self.timed_path.path.tangent(w)
        point_speed = float(np.linalg.norm(velocity))

        def speed_law(psi_r: float, theta_r: float, x_e: float) -> float:
            speed = tracking_speed(point_speed, psi_r, theta_r, x_e, self.gains.k_x)
            return min(max(speed, 0.0), self.max_speed_m_s)

        return _reference(t, w, point, tangent, state, self.gains, speed_law)


class LosPathFollowing:
    """Path following: the virtual point moves by the speed law w_dot = U_p / |p_p'(w)|.

    Stateful (w), integrated by forward Euler between calls; ``t`` must increase.

    Args:
        path: the path p_p(w).
        gains: LOS gains.
        desired_speed_m_s: the vehicle's speed reference u_d, m/s.
        w0: initial path parameter.

    Raises:
        GuidanceError: on a call with a time earlier than the previous one.
    """

    def __init__(self, path: Path, gains: LosGains, desired_speed_m_s: float, w0: float = 0.0) -> None:
        self.path = path
        self.gains = gains
        self.desired_speed_m_s = float(desired_speed_m_s)
        self.w0 = float(w0)
        self.reset()

    done = False
    """Path following never finishes: the episode runs its planned duration."""

    def reset(self) -> None:
        """Virtual point back to w0."""
        self._w = self.w0
        self._t_prev: float | None = None
        self._w_dot = 0.0

    @property
    def w(self) -> float:
        """Current path parameter."""
        return self._w

    def update(self, t: float, state: NavState) -> LosReference:
        """Advance the virtual point to ``t`` (s) and return the LOS reference."""
        if self._t_prev is not None:
            if t < self._t_prev:
                raise GuidanceError(f"time went backwards: {t} < {self._t_prev}")
            self._w += self._w_dot * (t - self._t_prev)
        self._t_prev = t
        point = self.path.position(self._w)
        tangent = self.path.tangent(self._w)
        ref = _reference(
            t, self._w, point, tangent, state, self.gains, lambda *_: self.desired_speed_m_s
        )
        speed = math.sqrt(sum(c * c for c in state.velocity_ned()))
        u_p = virtual_point_speed(speed, ref.psi_r, ref.theta_r, ref.x_e, self.gains.k_x)
        self._w_dot = u_p / float(np.linalg.norm(tangent))
        return ref
