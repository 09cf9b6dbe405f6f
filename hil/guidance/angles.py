"""Small pure angle and rotation helpers shared by the guidance laws (Fossen's ``ssa``, ``Rz``, ``Ry``)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from firmware_iface.angles import wrap_angle
from hil.navstate import NavState

_LOW_SPEED_M_S = 0.05
"""Below this speed the course angles of the velocity are noise: fall back to the attitude."""


def rot_z(psi: float) -> NDArray[np.float64]:
    """Rotation about z by psi, rad (Fossen eq. 2.14 block)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(theta: float) -> NDArray[np.float64]:
    """Rotation about y by theta, rad; positive theta lifts the x axis (nose up in NED)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def direction_angles(dx: float, dy: float, dz: float) -> tuple[float, float]:
    """Azimuth and elevation of an NED vector, rad.

    Azimuth = atan2(dy, dx); elevation = atan2(-dz, horizontal), positive when the vector
    climbs (dz < 0), matching the pitch convention theta > 0 nose-up.
    """
    return math.atan2(dy, dx), math.atan2(-dz, math.hypot(dx, dy))


def course_angles(state: NavState) -> tuple[float, float]:
    """Course chi and flight-path elevation upsilon of the earth-frame velocity, rad.

    Below 5 cm/s the velocity's direction is dominated by noise, so heading psi and pitch
    theta are returned instead.
    """
    xd, yd, zd = state.velocity_ned()
    if math.sqrt(xd * xd + yd * yd + zd * zd) < _LOW_SPEED_M_S:
        return wrap_angle(state.psi), state.theta
    return direction_angles(xd, yd, zd)


MAX_FLOW_ANGLE_RAD = math.radians(15.0)
"""Bound on |beta| and |alpha| used for the autopilot references, rad.

A flying hull sees a few degrees; larger values mean the velocity no longer follows the
attitude (at the surface, at low speed). Unbounded, theta_d = upsilon_d + alpha then tracks
theta itself and the pitch loop loses its feedback (seen on the SIL plant at the surface).
"""


def flow_angles(state: NavState) -> tuple[float, float]:
    """Sideslip beta = atan2(v, u) and angle of attack alpha = atan2(w, u), rad.

    Each is clipped to +-``MAX_FLOW_ANGLE_RAD``; both are 0 when u <= 0.05 m/s.
    """
    if state.u <= _LOW_SPEED_M_S:
        return 0.0, 0.0
    lim = MAX_FLOW_ANGLE_RAD
    beta, alpha = math.atan2(state.v, state.u), math.atan2(state.w, state.u)
    return min(max(beta, -lim), lim), min(max(alpha, -lim), lim)
