"""Shared test helpers for guidance: a kinematic test vehicle (as the ``fly`` fixture)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_iface.angles import wrap_angle
from hil.navstate import NavState


def fly(guidance, p0, chi0: float, ups0: float, speed0: float, duration_s: float,
        dt: float = 0.1, lag_s: float = 1.0, speed_lag_s: float = 2.0) -> np.ndarray:  # fmt: skip
    """Rows [t, x_e, y_e, z_e, distance to the virtual point, u_d] of a run of ``guidance``."""
    p = np.array(p0, dtype=float)
    chi, ups, speed = chi0, ups0, speed0
    rows = []
    for k in range(round(duration_s / dt)):
        t = k * dt
        state = NavState(p[0], p[1], p[2], 0.0, ups, chi, speed, 0.0, 0.0, 0.0, 0.0, 0.0)
        ref = guidance.update(t, state)
        rows.append((t, ref.x_e, ref.y_e, ref.z_e, float(np.linalg.norm(p - ref.path_point)), ref.u_d))
        chi += dt / lag_s * wrap_angle(ref.chi_d - chi)
        ups += dt / lag_s * (ref.upsilon_d - ups)
        speed += dt / speed_lag_s * (ref.u_d - speed)
        p = p + speed * dt * np.array(
            [math.cos(ups) * math.cos(chi), math.cos(ups) * math.sin(chi), -math.sin(ups)]
        )
    return np.array(rows)


@pytest.fixture(name="fly")
def _fly_fixture():
    """The :func:`fly` helper."""
    return fly
