"""Physics of the plant: behaviour that a wrong sign or a wrong coefficient would break."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_iface.messages import ActuatorCommand
from sim.dynamics import kinetic_energy
from sim.environment import CurrentConfig
from sim.params import load_params
from sim.plant import Plant
from sim.sensors import SensorConfig
from tests.sim.conftest import FIN_LIMIT, run_held

# Documented in README.md ("The plant"): the figures the tests hold the model to.
STEADY_SURGE_RANGE_M_S = (1.8, 2.0)  # full rpm, straight and level; margin over the paper's 1.2 m/s
TURN_DIAMETER_RANGE_M = (6.0, 20.0)  # 15 deg rudder at full rpm (4-13 hull lengths)
STEP_HALVING_TOL_M = 5e-3  # max position change over 60 s when dt goes 0.05 -> 0.025 s
STEP_HALVING_TOL_RAD = 1e-3


def test_buoyant_hull_rises_with_propeller_off() -> None:
    p = Plant()
    p.reset(eta=[0, 0, 10, 0, 0, 0])
    p.apply(ActuatorCommand(0, 0, 0))
    p.advance(20.0)
    s = p.state
    assert s.eta[2] < 10.0 - 2.0, "2.9 % positive buoyancy must lift the hull several metres in 20 s"
    assert s.nu[2] < -0.1, "still rising (w < 0 is up)"
    assert abs(s.eta[4]) < 0.05 and abs(s.eta[3]) < 0.05, "no thrust, no fins: it rises level"


def test_buoyant_hull_floats_at_the_surface_instead_of_flying_out() -> None:
    p = Plant()
    p.reset(eta=[0, 0, 3, 0, 0, 0])
    z = []
    for _ in range(1500):
        p.advance(0.1)
        z.append(p.state.eta[2])
    z = np.array(z)
    radius = p.params["rigid_body.hull_radius"]
    assert z.min() > -radius, "the hull never leaves the water entirely"
    assert 0.0 < z[-1] < radius, "it settles partly emerged: the CB just below the surface"
    assert abs(p.state.nu[2]) < 1e-3, "and comes to rest"


def test_full_rpm_straight_run_settles_at_documented_speed(plant: Plant) -> None:
    rows = run_held(plant, 3000, 90.0)
    u = rows[:, 7]
    lo, hi = STEADY_SURGE_RANGE_M_S
    assert lo <= u[-1] <= hi
    assert abs(u[-1] - u[-100]) < 1e-3, "settled: surge changed by under 1 mm/s over the last 10 s"
    assert u[-1] > 1.2 * 1.4, "leaves margin over the paper's 1.2 m/s desired speed"


def test_surge_speed_rises_with_rpm() -> None:
    speeds = []
    for rpm in (2000, 2500, 3000):
        p = Plant()
        p.reset(eta=[0, 0, 20, 0, 0, 0], nu=[1.0, 0, 0, 0, 0, 0])
        speeds.append(run_held(p, rpm, 60.0)[-1, 7])
    assert speeds[0] < speeds[1] < speeds[2]
    # Thrust ~ n^2 and drag ~ u^2: speed roughly proportional to rpm. (Much below 2000 rpm the
    # fins cannot carry the 6.8 N of net buoyancy, the hull rises nose down (Mww, Munk) and the
    # buoyancy's along-body component eats the thrust, so slow runs are not proportional.)
    assert speeds[0] / speeds[2] == pytest.approx(2 / 3, rel=0.15)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_rudder_step_gives_plausible_turning_circle(sign: float) -> None:
    p = Plant()
    p.reset(eta=[0, 0, 20, 0, 0, 0], nu=[1.5, 0, 0, 0, 0, 0])
    rows = run_held(p, 3000, 120.0, rudder=sign * FIN_LIMIT)
    x, y = rows[300:, 1], rows[300:, 2]
    diameter = 0.5 * ((x.max() - x.min()) + (y.max() - y.min()))
    lo, hi = TURN_DIAMETER_RANGE_M
    assert lo <= diameter <= hi
    r = rows[-1, 12]
    # Positive rudder turns the nose to port: negative yaw rate.
    assert np.sign(r) == -sign


def test_turning_circle_is_mirror_symmetric() -> None:
    out = {}
    for sign in (1.0, -1.0):
        p = Plant()
        p.reset(eta=[0, 0, 20, 0, 0, 0], nu=[1.5, 0, 0, 0, 0, 0])
        rows = run_held(p, 3000, 120.0, rudder=sign * FIN_LIMIT)[300:]
        out[sign] = (np.ptp(rows[:, 1]), np.ptp(rows[:, 2]), rows[:, 12].mean(), rows[:, 4].mean(), rows[:, 7].mean())
    (dx_a, dy_a, r_a, phi_a, u_a), (dx_b, dy_b, r_b, phi_b, u_b) = out[1.0], out[-1.0]
    # Mirrored in the x-z plane: same circle, opposite yaw rate. The propeller's reaction torque
    # (a constant roll bias) is the one asymmetry, so allow 3 %.
    assert dx_a == pytest.approx(dx_b, rel=0.03) and dy_a == pytest.approx(dy_b, rel=0.03)
    assert r_a == pytest.approx(-r_b, rel=0.03)
    assert u_a == pytest.approx(u_b, rel=0.03)
    assert np.sign(phi_a) == -np.sign(phi_b), "the hull banks the other way"


def test_elevator_sign_positive_dives() -> None:
    end = {}
    for elevator_deg in (10.0, 0.0, -10.0):
        p = Plant()
        p.reset(eta=[0, 0, 20, 0, 0, 0], nu=[1.5, 0, 0, 0, 0, 0])
        rows = run_held(p, 2500, 6.0, elevator=math.radians(elevator_deg))
        end[elevator_deg] = (rows[-1, 3], rows[-1, 5])
    (z_pos, th_pos), (z_0, th_0), (z_neg, th_neg) = end[10.0], end[0.0], end[-10.0]
    assert th_pos < th_0 < th_neg, "positive elevator pitches the nose down"
    assert z_pos > z_0 > z_neg + 1.0, "and so the vehicle goes deeper"


def test_kinetic_energy_decays_without_thrust() -> None:
    # Neutral buoyancy so that no potential energy feeds the motion: only damping is left.
    params = load_params().with_overrides({"rigid_body.buoyancy": load_params()["rigid_body.weight"]})
    p = Plant(params)
    p.reset(eta=[0, 0, 20, 0.1, 0.05, 0], nu=[1.5, 0.1, 0.1, 0.2, 0.05, 0.05])
    energy = [kinetic_energy(params, p.state.nu_r)]
    for _ in range(600):
        p.advance(0.1)
        energy.append(kinetic_energy(params, p.state.nu_r))
    energy = np.array(energy)
    assert energy[-1] < 0.01 * energy[0]
    assert energy[1:].max() <= energy[0]
    assert np.all(np.diff(energy[::10]) < 1e-9), "decays second by second"


@pytest.mark.parametrize("held", [False, True])
def test_halving_the_step_changes_a_60s_run_by_less_than_tolerance(held: bool) -> None:
    rows = []
    for dt in (0.05, 0.025):
        p = Plant(dt=dt)
        p.reset(eta=[0, 0, 20, 0, 0, 0], nu=[0.5, 0, 0, 0, 0, 0])
        if held:
            rows.append(run_held(p, 3000, 60.0, rudder=math.radians(10)))
        else:
            rows.append(run_held(p, 3000, 60.0, rudder=0.0, elevator=0.0))
    a, b = rows
    assert np.abs(a[:, 1:4] - b[:, 1:4]).max() < STEP_HALVING_TOL_M
    assert np.abs(a[:, 4:7] - b[:, 4:7]).max() < STEP_HALVING_TOL_RAD
    assert a[:, 7].mean() > 1.2, "the run actually went somewhere (mean surge over 1.2 m/s)"


def test_runs_are_reproducible_for_a_seed() -> None:
    def telemetry(seed: int) -> list:
        p = Plant(sensors=SensorConfig.uniform(0.005), current=CurrentConfig(0.2, 1.0, 0.05, 0.3, 20.0), seed=seed)
        p.reset(eta=[0, 0, 5, 0, 0, 0], nu=[1, 0, 0, 0, 0, 0])
        p.apply(ActuatorCommand(2000, 0.05, -0.05))
        out = []
        for _ in range(100):
            p.advance(0.2)
            out.append(p.measure())
        return out

    assert telemetry(7) == telemetry(7)
    assert telemetry(7) != telemetry(8)


def test_current_carries_a_still_hull() -> None:
    params = load_params().with_overrides({"rigid_body.buoyancy": load_params()["rigid_body.weight"]})
    p = Plant(params, current=CurrentConfig(speed_m_s=0.3, direction_rad=math.pi / 2))
    p.reset(eta=[0, 0, 10, 0, 0, 0])
    p.advance(100.0)
    s = p.state
    assert s.eta[1] == pytest.approx(30.0, rel=1e-3), "drifts east with the water"
    assert abs(s.eta[0]) < 1e-6
    assert np.allclose(s.nu_r, 0.0, atol=1e-9), "at rest relative to the water"
    assert s.nu[1] == pytest.approx(0.3), "the DVL (over ground) sees the drift as sway"
