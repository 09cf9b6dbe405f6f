"""3D LOS law: the exact desired angles, error geometry and signs, speed law, and convergence."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from firmware_iface.angles import wrap_angle
from hil.guidance import (
    GuidanceError,
    LinearRamp,
    LosGains,
    LosPathFollowing,
    LosPathTracking,
    StraightLine,
    TimedPath,
    desired_course,
    direction_angles,
    paper_helix,
    path_angles,
    path_errors,
    rot_y,
    rot_z,
    steering_angles,
    tracking_speed,
    virtual_point_speed,
)
from hil.navstate import NavState

half = st.floats(-1.5, 1.5)
full = st.floats(-math.pi, math.pi)


@given(full, half, half, half)
def test_desired_course_equals_composed_rotations(psi_p: float, theta_p: float, psi_r: float, theta_r: float) -> None:
    # Desired direction in {F} is Rz(psi_r) Ry(theta_r) e1; in NED R_F = Rz(psi_p) Ry(theta_p).
    d = rot_z(psi_p) @ rot_y(theta_p) @ rot_z(psi_r) @ rot_y(theta_r) @ np.array([1.0, 0.0, 0.0])
    chi_ref, ups_ref = direction_angles(*d)
    chi_d, ups_d = desired_course(psi_p, theta_p, psi_r, theta_r)
    assert ups_d == pytest.approx(ups_ref, abs=1e-9)
    if math.cos(ups_ref) > 1e-6:  # azimuth undefined straight up/down
        assert wrap_angle(chi_d - chi_ref) == pytest.approx(0.0, abs=1e-7)


def test_paper_eq_7_14_as_printed_is_wrong() -> None:
    def printed_sin_ups(theta_p: float, psi_r: float, theta_r: float) -> float:
        return math.sin(theta_p) * math.cos(psi_r) * math.cos(theta_r) + math.cos(theta_p) * math.cos(theta_r)

    # On the path (no steering) the printed argument of asin exceeds 1: undefined.
    assert printed_sin_ups(0.1, 0.0, 0.0) > 1.0
    printed = math.asin(printed_sin_ups(0.2, 0.3, 1.0))
    assert abs(printed - desired_course(1.0, 0.2, 0.3, 1.0)[1]) > 0.3


def test_path_frame_rows_are_the_rotated_axes() -> None:
    psi_p, theta_p = 0.7, -0.3
    r_f = rot_z(psi_p) @ rot_y(theta_p)
    d = np.array([1.5, -2.0, 0.7])
    np.testing.assert_allclose(path_errors(d, np.zeros(3), psi_p, theta_p), r_f.T @ d, atol=1e-12)
    # Tangent (1, 1, -z') climbs: theta_p > 0.
    assert path_angles((1.0, 1.0, -0.5))[1] > 0
    assert path_angles((1.0, 1.0, -0.5))[0] == pytest.approx(math.pi / 4)


def test_error_signs_and_steering_back_to_the_path() -> None:
    gains = LosGains(delta_y_m=10.0, delta_z_m=10.0)
    psi_p, theta_p = path_angles((1.0, 0.0, 0.0))  # path due north, level
    # Starboard (east) of the path: y_e > 0, steer to port (chi_d < psi_p).
    x_e, y_e, z_e = path_errors((0.0, 2.0, 0.0), (0.0, 0.0, 0.0), psi_p, theta_p)
    assert y_e == pytest.approx(2.0) and x_e == 0.0 and z_e == 0.0
    psi_r, theta_r = steering_angles(y_e, z_e, gains)
    assert psi_r < 0 and desired_course(psi_p, theta_p, psi_r, theta_r)[0] < psi_p
    # Below the path (z larger): z_e > 0, climb (upsilon_d > theta_p).
    x_e, y_e, z_e = path_errors((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), psi_p, theta_p)
    assert z_e == pytest.approx(3.0)
    psi_r, theta_r = steering_angles(y_e, z_e, gains)
    assert theta_r > 0 and desired_course(psi_p, theta_p, psi_r, theta_r)[1] > theta_p
    # Ahead of the point: x_e > 0, the point speeds up (following) / the vehicle slows (tracking).
    x_e, _, _ = path_errors((4.0, 0.0, 0.0), (0.0, 0.0, 0.0), psi_p, theta_p)
    assert x_e == pytest.approx(4.0)
    assert virtual_point_speed(1.0, 0.0, 0.0, x_e, 0.1) > 1.0
    assert tracking_speed(1.0, 0.0, 0.0, x_e, 0.1) < 1.0


def test_vehicle_on_the_path_heading_along_it_gets_no_steering() -> None:
    timed = paper_helix()
    t = 37.0
    p, v = timed.position(t), timed.velocity(t)
    chi, ups = direction_angles(*v)
    state = NavState(p[0], p[1], p[2], 0.0, ups, chi, float(np.linalg.norm(v)), 0, 0, 0, 0, 0)
    ref = LosPathTracking(timed, LosGains()).update(t, state)
    assert max(abs(ref.x_e), abs(ref.y_e), abs(ref.z_e)) < 1e-9
    assert ref.e_chi == pytest.approx(0.0, abs=1e-12) and ref.e_upsilon == pytest.approx(0.0, abs=1e-12)
    assert ref.u_d == pytest.approx(math.hypot(60 * 0.02618, 0.01) * 0.6)
    assert ref.e_mu == pytest.approx(0.0, abs=1e-12)


@given(st.floats(0.0, 3.0), st.floats(-50, 50), st.floats(-50, 50), st.floats(-50, 50), st.floats(0.0, 1.0))
def test_speed_law_makes_the_lyapunov_derivative_non_positive(
    speed: float, x_e: float, y_e: float, z_e: float, k_x: float
) -> None:
    gains = LosGains(k_x=k_x, delta_y_m=7.0, delta_z_m=9.0)
    psi_r, theta_r = steering_angles(y_e, z_e, gains)
    u_p = virtual_point_speed(speed, psi_r, theta_r, x_e, k_x)
    # Paper eq. 7.11 with eq. 7.12: V_dot = -k_x x_e^2 + U (y_e s(psi_r) c(th_r) - z_e s(th_r)).
    v_dot = (
        x_e * (speed * math.cos(psi_r) * math.cos(theta_r) - u_p)
        + y_e * speed * math.sin(psi_r) * math.cos(theta_r)
        - z_e * speed * math.sin(theta_r)
    )
    assert v_dot <= 1e-12


def test_errors_name_the_position_from_the_path_point() -> None:
    # The policy state may name x_e, y_e, z_e: their norm is the distance the path metric averages.
    timed = paper_helix()
    t = 21.0
    p = np.asarray(timed.position(t)) + np.array([1.0, -2.0, 0.5])
    state = NavState(p[0], p[1], p[2], 0.0, 0.0, 1.0, 0.9, 0, 0, 0, 0, 0)
    errors = LosPathTracking(timed, LosGains()).update(t, state).errors()
    assert {"e_mu", "e_upsilon", "e_chi", "e_psi", "e_theta", "x_e", "y_e", "z_e"} == set(errors)
    dist = math.sqrt(errors["x_e"] ** 2 + errors["y_e"] ** 2 + errors["z_e"] ** 2)
    assert dist == pytest.approx(math.sqrt(1.0 + 4.0 + 0.25), rel=1e-9)
    assert errors["y_e"] != 0.0 and errors["z_e"] != 0.0


def test_tracking_speed_is_clipped() -> None:
    timed = TimedPath(StraightLine((0, 0, 0), (1, 0, 0)), LinearRamp(2.0))
    behind = NavState(-100.0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0)
    guid = LosPathTracking(timed, LosGains(k_x=1.0), max_speed_m_s=2.5)
    assert guid.update(0.0, behind).u_d == 2.5
    ahead = NavState(100.0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0)
    assert guid.update(0.0, ahead).u_d == 0.0


def test_following_converges_on_a_straight_line(fly) -> None:
    line = StraightLine((0.0, 0.0, 0.0), (1.0, 1.0, 0.2))
    guid = LosPathFollowing(line, LosGains(k_x=0.5, delta_y_m=10.0, delta_z_m=10.0), desired_speed_m_s=1.5)
    rows = fly(guid, (0.0, 20.0, 5.0), 0.0, 0.0, 1.5, 150.0)
    assert np.hypot(rows[0, 2], rows[0, 3]) > 10.0
    assert np.abs(rows[-1, 1:4]).max() < 1e-2
    assert guid.w > 100.0  # the virtual point moved along with the vehicle
    with pytest.raises(GuidanceError):
        guid.update(1.0, NavState.from_array(np.zeros(12)))


def test_tracking_converges_on_the_helix(fly) -> None:
    guid = LosPathTracking(paper_helix(), LosGains(k_x=0.1, delta_y_m=15.0, delta_z_m=15.0))
    rows = fly(guid, (60.0, 3.0, 1.0), 3 * math.pi / 4, 0.0, 0.5, 100.0)
    assert rows[0, 4] > 3.0
    assert rows[-200:, 4].max() < 0.4  # last 20 s within 0.4 m of the moving point
    assert np.abs(rows[-1, 5] - 0.9425) < 0.05  # the speed settles at the point's speed


def test_authors_gains_converge_slowly_but_stay_bounded_on_the_helix(fly) -> None:
    # Delta = 150 m and k_x = 0.001 (the authors' MATLAB): the start transient decays over minutes,
    # so a 100 s run is dominated by it even for a vehicle with a 0.1 s course lag.
    rows = fly(LosPathTracking(paper_helix(), LosGains()), (60.0, 3.0, 1.0), 3 * math.pi / 4, 0.0, 0.5, 400.0,
               lag_s=0.1)  # fmt: skip
    first, last = rows[rows[:, 0] < 100.0], rows[rows[:, 0] > 300.0]
    assert rows[:, 4].max() < 3.5
    assert np.abs(first[:, 2]).max() > 1.0
    assert last[:, 4].max() < 1.0


def test_gains_validation() -> None:
    with pytest.raises(GuidanceError):
        LosGains(delta_y_m=0.0)
    with pytest.raises(GuidanceError):
        LosGains(steering="sigmoid")
    assert steering_angles(1e6, 0.0, LosGains(steering="tanh"))[0] == pytest.approx(-1.0)
