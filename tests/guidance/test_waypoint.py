"""Waypoint guidance: angles, wrapping, switching and stopping."""

from __future__ import annotations

import math

import pytest

from hil.guidance import GuidanceError, WaypointGuidance, waypoint_angles
from hil.navstate import NavState


def at(x: float, y: float, z: float, psi: float = 0.0, theta: float = 0.0, u: float = 1.0) -> NavState:
    return NavState(x, y, z, 0.0, theta, psi, u, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_azimuth_and_elevation_conventions() -> None:
    psi_d, theta_d, dist = waypoint_angles((0, 0, 0), (40, 40, 10))
    assert psi_d == pytest.approx(math.pi / 4)
    assert theta_d == pytest.approx(-math.atan2(10, math.hypot(40, 40)))  # deeper: nose down
    assert theta_d < 0
    assert dist == pytest.approx(math.sqrt(40**2 + 40**2 + 10**2))
    assert waypoint_angles((0, 0, 5), (10, 0, 5))[1] == 0.0  # same depth: level
    assert waypoint_angles((0, 0, 5), (10, 0, 0))[1] > 0  # shallower: nose up
    assert waypoint_angles((0, 0, 0), (-10, -1e-9, 0))[0] == pytest.approx(-math.pi)


def test_heading_error_is_wrapped() -> None:
    g = WaypointGuidance([(-100.0, -10.0, 0.0)], 1.2)
    ref = g.update(0.0, at(0, 0, 0, psi=math.radians(170)))
    # Target at about -174 deg; 170 -> -174 is a 16 deg turn to starboard, not 344 to port.
    assert ref.e_psi == pytest.approx(math.radians(16.0), abs=math.radians(0.5))
    assert -math.pi < ref.e_psi <= math.pi


def test_errors_and_hold_depth() -> None:
    g = WaypointGuidance([(50.0, 0.0, 3.0)], 1.2, hold_depth_m=5.0)
    ref = g.update(0.0, at(0, 0, 1.0, theta=0.1, u=0.7))
    assert ref.z_d == 5.0 and ref.e_z == pytest.approx(4.0)
    assert ref.e_u == pytest.approx(0.5)
    assert ref.e_theta == pytest.approx(ref.theta_d - 0.1)
    assert set(ref.errors()) == {"e_psi", "e_theta", "e_u", "e_z"}
    assert g.update(12.0, at(0, 0, 1.0, theta=0.1, u=0.7)) == ref  # t does not move the sequence
    assert WaypointGuidance([(50.0, 0.0, 3.0)], 1.2).update(0.0, at(0, 0, 1.0)).z_d == 3.0


def test_switches_within_three_metres_and_stops_within_one() -> None:
    g = WaypointGuidance([(30.0, 30.0, 10.0), (90.0, 100.0, 10.0)], 1.2)
    ref = g.update(0.0, at(30.0 - 3.01, 30.0, 10.0))
    assert ref.index == 0 and not ref.switched
    ref = g.update(0.0, at(30.0 - 2.99, 30.0, 10.0))
    assert ref.index == 1 and ref.switched and not ref.done
    assert ref.target == (90.0, 100.0, 10.0)
    assert not g.update(0.0, at(90.0, 100.0 - 1.01, 10.0)).done  # inside 3 m of the last: no switch, not done
    assert g.update(0.0, at(90.0, 100.0 - 0.99, 10.0)).done
    assert g.update(0.0, at(0, 0, 0)).done  # latched
    g.reset()
    assert g.index == 0 and not g.done


def test_several_targets_inside_the_radius_switch_in_one_update() -> None:
    g = WaypointGuidance([(0, 0, 0), (1, 0, 0), (50, 0, 0)], 1.0)
    ref = g.update(0.0, at(0.5, 0, 0))
    assert ref.index == 2


@pytest.mark.parametrize(
    "kwargs",
    [
        {"targets": []},
        {"targets": [(1.0, 2.0)]},
        {"targets": [(1.0, 2.0, 3.0)], "stop_radius_m": 4.0},
        {"targets": [(1.0, 2.0, 3.0)], "stop_radius_m": 0.0},
    ],
)
def test_bad_configuration_raises(kwargs: dict) -> None:
    with pytest.raises(GuidanceError):
        WaypointGuidance(desired_surge_m_s=1.0, **kwargs)
