"""Angle helpers and NavState kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_iface.angles import wrap_angle
from hil.guidance.angles import course_angles, direction_angles, flow_angles, rot_y, rot_z
from hil.navstate import NavState

angles = st.floats(-50.0, 50.0, allow_nan=False)


@given(angles)
def test_wrap_to_pi_range_and_equivalence(a: float) -> None:
    w = wrap_angle(a)
    assert -math.pi < w <= math.pi
    k = (a - w) / (2 * math.pi)
    assert abs(k - round(k)) < 1e-9


def test_wrap_to_pi_keeps_plus_pi_and_maps_minus_pi() -> None:
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(math.radians(190.0)) == pytest.approx(math.radians(-170.0))


def test_direction_angles_sign_convention() -> None:
    # Deeper (dz > 0 with z down) is below the horizon: negative elevation, like a nose-down pitch.
    assert direction_angles(10.0, 0.0, 10.0) == pytest.approx((0.0, -math.pi / 4))
    assert direction_angles(0.0, 5.0, -5.0) == pytest.approx((math.pi / 2, math.pi / 4))


def _rot_x(phi: float) -> np.ndarray:
    c, s = math.cos(phi), math.sin(phi)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


@given(st.lists(st.floats(-1.2, 1.2), min_size=6, max_size=6))
def test_velocity_ned_is_rzyx_times_body_velocity(values: list[float]) -> None:
    phi, theta, psi, u, v, w = values
    s = NavState(0, 0, 0, phi, theta, psi, u, v, w, 0, 0, 0)
    expected = rot_z(psi) @ rot_y(theta) @ _rot_x(phi) @ np.array([u, v, w])
    np.testing.assert_allclose(s.velocity_ned(), expected, atol=1e-12)


def test_navstate_array_round_trip_and_views() -> None:
    a = np.arange(12.0)
    s = NavState.from_array(a)
    np.testing.assert_array_equal(s.to_array(), a)
    np.testing.assert_array_equal(s.eta, a[:6])
    np.testing.assert_array_equal(s.nu, a[6:])
    assert NavState.from_eta_nu(a[:6], a[6:]) == s
    with pytest.raises(ValueError, match="12"):
        NavState.from_array(np.zeros(11))
    assert not NavState.from_array(np.r_[np.zeros(11), np.nan]).is_finite()


def test_euler_rates_level_vehicle_are_body_rates() -> None:
    s = NavState(0, 0, 0, 0, 0, 1.0, 1, 0, 0, 0.1, 0.2, 0.3)
    assert s.euler_rates() == pytest.approx((0.1, 0.2, 0.3))
    rolled = NavState(0, 0, 0, math.pi / 2, 0, 0, 1, 0, 0, 0, 0.2, 0.0)
    assert rolled.euler_rates()[2] == pytest.approx(0.2)  # rolled 90 deg: q turns the heading


def test_course_angles_follow_velocity_not_heading() -> None:
    # Nose north, pitched down 10 deg, with heave: velocity points below the nose.
    s = NavState(0, 0, 0, 0, math.radians(-10), 0, 1.0, 0, 0.1, 0, 0, 0)
    chi, ups = course_angles(s)
    assert chi == pytest.approx(0.0)
    assert ups == pytest.approx(math.radians(-10) - math.atan2(0.1, 1.0))
    beta, alpha = flow_angles(s)
    assert alpha == pytest.approx(math.atan2(0.1, 1.0)) and beta == 0.0
    # Beyond a flying hull's range the flow angles are clipped.
    sinking = NavState(0, 0, 0, 0, 0, 0, 0.3, 0, 0.5, 0, 0, 0)
    assert flow_angles(sinking)[1] == pytest.approx(math.radians(15.0))
    # Almost still: fall back to attitude.
    still = NavState(0, 0, 0, 0, 0.2, 3.0, 0.01, 0, 0, 0, 0, 0)
    assert course_angles(still) == pytest.approx((3.0, 0.2))


def test_wrap_angle_of_an_array_matches_the_scalar_one() -> None:
    a = np.r_[np.linspace(-20.0, 20.0, 401), math.pi, -math.pi, 3 * math.pi]
    w = wrap_angle(a)
    assert w.shape == a.shape and np.all((w > -math.pi) & (w <= math.pi))
    np.testing.assert_allclose(w, [wrap_angle(float(x)) for x in a], atol=1e-12)
    assert wrap_angle(np.float64(0.3)) == 0.3 and isinstance(wrap_angle(np.float64(0.3)), float)
