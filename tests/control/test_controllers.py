"""Baseline controllers: output signs under the firmware's conventions, completion, time, factory."""

from __future__ import annotations

import dataclasses
import math

import pytest

from firmware_iface.messages import ActuatorCommand
from hil.control import Controller, ControllerConfigError, ControlTimeError
from hil.guidance import LosPathTracking, WaypointGuidance
from hil.navstate import NavState
from hil.scenario import Scenario, load_scenario


def state(x=0.0, y=0.0, z=5.0, psi=0.0, theta=0.0, u=1.2, **kw) -> NavState:  # type: ignore[no-untyped-def]
    base = {"x": x, "y": y, "z": z, "phi": 0.0, "theta": theta, "psi": psi, "u": u}
    base.update({"v": 0.0, "w": 0.0, "p": 0.0, "q": 0.0, "r": 0.0})
    base.update(kw)
    return NavState(**base)


def with_targets(sc: Scenario, targets) -> Scenario:  # type: ignore[no-untyped-def]
    return dataclasses.replace(sc, course=dataclasses.replace(sc.course, targets_m=tuple(targets)))


@pytest.fixture(scope="module")
def waypoint() -> Scenario:
    return load_scenario("waypoint")


@pytest.fixture(scope="module")
def depth() -> Scenario:
    return load_scenario("depth")


@pytest.fixture(scope="module")
def path() -> Scenario:
    return load_scenario("path")


def test_every_scenario_has_a_controller_satisfying_the_protocol() -> None:
    for name in ("waypoint", "depth", "depth3", "path"):
        ctl = load_scenario(name).make_controller()
        assert isinstance(ctl, Controller)
        sc = load_scenario(name)
        cmd = ctl(0.0, NavState.from_eta_nu(sc.start.eta, sc.start.nu))
        assert isinstance(cmd, ActuatorCommand)
        assert all(isinstance(v, float) and math.isfinite(v) for v in ctl.internals().values())


@pytest.mark.parametrize("name", ["waypoint", "depth"])
def test_target_to_starboard_gives_negative_rudder(name: str) -> None:
    sc = with_targets(load_scenario(name), [(50.0, 20.0, 5.0)])  # ahead and to the right (east) of north
    assert sc.make_controller()(0.0, state(psi=0.0)).rudder_rad < 0
    port = with_targets(load_scenario(name), [(50.0, -20.0, 5.0)])
    assert port.make_controller()(0.0, state(psi=0.0)).rudder_rad > 0


def test_waypoint_target_deeper_gives_positive_elevator(waypoint: Scenario) -> None:
    deeper = with_targets(waypoint, [(50.0, 0.0, 15.0)])
    assert deeper.make_controller()(0.0, state(z=5.0)).elevator_rad > 0
    shallower = with_targets(waypoint, [(50.0, 0.0, 1.0)])
    assert shallower.make_controller()(0.0, state(z=5.0)).elevator_rad < 0


def test_depth_cascade_dives_when_shallow_and_climbs_when_deep(depth: Scenario) -> None:
    ctl = depth.make_controller()  # hold depth 5 m
    assert ctl(0.0, state(x=0, y=0, z=1.0, psi=math.pi / 4)).elevator_rad > 0
    ctl.reset()
    assert ctl(0.0, state(x=0, y=0, z=9.0, psi=math.pi / 4)).elevator_rad < 0
    assert ctl.internals()["theta_d"] > 0  # too deep: nose up


def test_speed_loop_pushes_when_slow(waypoint: Scenario) -> None:
    ctl = waypoint.make_controller()
    slow = ctl(0.0, state(u=0.5, z=10.0, x=-50.0, y=-50.0, psi=math.pi / 4)).propeller_rpm
    ctl.reset()
    fast = ctl(0.0, state(u=1.9, z=10.0, x=-50.0, y=-50.0, psi=math.pi / 4)).propeller_rpm
    assert slow > 1675.0 * 1.2 > fast


def test_done_gives_a_neutral_command(waypoint: Scenario) -> None:
    ctl = with_targets(waypoint, [(10.0, 0.0, 5.0)]).make_controller()
    cmd = ctl(0.0, state(x=9.5, z=5.0))
    assert ctl.done
    assert (cmd.propeller_rpm, cmd.rudder_rad, cmd.elevator_rad) == (0.0, 0.0, 0.0)
    ctl.reset()
    assert not ctl.done


def test_training_phase_uses_the_training_target(waypoint: Scenario) -> None:
    guidance = waypoint.make_guidance(phase="train")
    assert isinstance(guidance, WaypointGuidance)
    assert guidance.targets == ((40.0, 40.0, 10.0),)


@pytest.mark.parametrize("kind", ["pid", "pid-autopilot"])
def test_los_controllers_steer_back_to_the_helix(path: Scenario, kind: str) -> None:
    guid = path.make_guidance()
    assert isinstance(guid, LosPathTracking)
    t = 20.0
    p, v = guid.timed_path.position(t), guid.timed_path.velocity(t)
    chi = math.atan2(v[1], v[0])
    # 5 m to starboard of the path (outside the helix, which turns to starboard), level, heading along it.
    starboard = (p[0] - 5 * math.sin(chi), p[1] + 5 * math.cos(chi), p[2])
    # Without the elevator trim feed-forward, which holds the elevator nose-up at this speed.
    ff = {**path.controller.feedforward, "elevator_trim_rad_m2_s2": 0.0}
    path = dataclasses.replace(path, controller=dataclasses.replace(path.controller, feedforward=ff))
    ctl = path.make_controller(kind)
    cmd = ctl(t, state(x=starboard[0], y=starboard[1], z=starboard[2], psi=chi, u=0.94))
    assert cmd.rudder_rad > 0  # turn to port, towards the path
    ctl.reset()
    above = state(x=p[0], y=p[1], z=p[2] - 3.0, psi=chi, u=0.94)
    assert ctl(t, above).elevator_rad > 0  # dive
    ctl.reset()
    below = state(x=p[0], y=p[1], z=p[2] + 3.0, psi=chi, u=0.94)
    assert ctl(t, below).elevator_rad < 0  # climb


def test_time_must_increase(waypoint: Scenario) -> None:
    ctl = waypoint.make_controller()
    ctl(1.0, state())
    with pytest.raises(ControlTimeError):
        ctl(1.0, state())
    with pytest.raises(ControlTimeError):
        ctl(math.nan, state())


def test_factory_rejects_unknown_kinds_and_missing_loops(waypoint: Scenario, path: Scenario) -> None:
    with pytest.raises(ControllerConfigError, match="pid-autopilot"):
        waypoint.make_controller("pid-autopilot")
    loops = {k: v for k, v in path.controller.loops.items() if k != "heading"}
    broken = dataclasses.replace(path, controller=dataclasses.replace(path.controller, loops=loops))
    with pytest.raises(ControllerConfigError, match="heading"):
        broken.make_controller("pid-autopilot")
    ff = {k: v for k, v in path.controller.feedforward.items() if k != "yaw_r"}
    broken = dataclasses.replace(path, controller=dataclasses.replace(path.controller, feedforward=ff))
    with pytest.raises(ControllerConfigError, match="yaw_r"):
        broken.make_controller()


def test_elevator_trim_feedforward_grows_as_speed_falls() -> None:
    from hil.control import ActuatorMap, Autopilot, PidGains

    fin = PidGains(kp=1.0, out_min=-0.26, out_max=0.26)
    ap = Autopilot(PidGains(kp=100.0, out_min=0.0, out_max=3000.0), fin, fin, ActuatorMap(), 1675.0, -0.1)
    level = state(u=1.0)
    at_1 = ap.command(0.0, 0.2, level, 1.0, 0.0, 0.0).elevator_rad
    ap.reset()
    at_07 = ap.command(0.0, 0.2, state(u=0.7), 0.7, 0.0, 0.0).elevator_rad
    ap.reset()
    accelerating = ap.command(0.0, 0.2, state(u=0.5), 1.0, 0.0, 0.0).elevator_rad
    assert at_1 == pytest.approx(-0.1)  # nose-up trim for a buoyant hull: negative elevator
    assert at_07 == pytest.approx(-0.1 / 0.49)
    assert accelerating == pytest.approx(-0.1)  # below the desired speed the trim stays at u_d's
    ap.reset()
    assert ap.command(0.0, 0.2, state(z=0.0), 1.0, 0.0, 0.0).elevator_rad == 0.0  # no trim at the surface
    ap.reset()
    assert ap.command(0.0, 0.2, state(z=0.5, u=1.0), 1.0, 0.0, 0.0).elevator_rad == pytest.approx(-0.05)
