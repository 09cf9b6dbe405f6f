"""The filter's innovation gate: outliers refused and counted, persistent failure is unhealthy,
consistent readings pass (SIL plant as ground truth, faults injected into the readings)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from firmware_iface.messages import ActuatorCommand, Telemetry
from hil.navigation.ekf import UNHEALTHY_AFTER, NavigationFilter, NavNoise
from sim.plant import Plant
from sim.sensors import SensorConfig

VARIANCE = 0.005


def _fly(steps: int, corrupt=lambda k, tel: tel, seed: int = 3):  # type: ignore[no-untyped-def]
    """A turning, pitch-held run; ``corrupt`` may change each snapshot before the filter sees it."""
    plant = Plant(sensors=SensorConfig.uniform(VARIANCE), seed=seed)
    plant.reset(eta=[0, 0, 5, 0, 0, 0.7], nu=[1, 0, 0, 0, 0, 0])
    nav = NavigationFilter(NavNoise.uniform(VARIANCE))
    nav.initialise(0.0, plant.measure())
    worst_u = 0.0
    for k in range(steps):
        s = plant.state
        elevator = float(np.clip(2 * s.eta[4] + s.nu[4], -0.26, 0.26))
        plant.apply(ActuatorCommand(2500, 0.12 * math.sin(0.02 * k), elevator))
        plant.advance(0.1)
        est = nav.update(plant.time_s, corrupt(k, plant.measure()))
        worst_u = max(worst_u, abs(est.u - plant.state.nu[0]))
        if nav.unhealthy_reason is not None:
            break
    return nav, worst_u, k


def _shift_fix(tel: Telemetry, metres: float) -> Telemetry:
    return dataclasses.replace(tel, north_m=tel.north_m + metres)  # type: ignore[operator]


def test_consistent_readings_pass_the_gate() -> None:
    nav, worst_u, _ = _fly(900)
    assert nav.unhealthy_reason is None
    assert sum(nav.rejections.values()) <= 3, nav.rejections  # of 4500 group readings
    assert worst_u < 0.3


def test_one_fix_2000_m_off_is_refused_and_moves_nothing() -> None:
    nav, worst_u, _ = _fly(300, lambda k, tel: _shift_fix(tel, 2000.0) if k == 150 else tel)
    assert nav.rejections["position"] >= 1 and nav.unhealthy_reason is None
    assert worst_u < 0.3
    [rejection] = [r for r in nav.take_rejections() if r.group == "position" and r.distance2 > 1e6]
    assert rejection.in_a_row == 1 and rejection.threshold < 30


def test_fixes_that_stay_off_make_the_filter_unhealthy_after_a_few_in_a_row() -> None:
    nav, _, k = _fly(300, lambda k, tel: _shift_fix(tel, 200.0) if k >= 150 else tel)
    assert k == 150 + UNHEALTHY_AFTER - 1
    assert nav.unhealthy_reason is not None and "position" in nav.unhealthy_reason


def test_the_first_fix_is_taken_however_far_from_the_guess() -> None:
    nav = NavigationFilter(NavNoise.uniform(VARIANCE))
    nav.initialise(0.0, Telemetry(0.0, depth_m=1.0, roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0), position_guess=(0, 0))
    state = nav.update(0.1, Telemetry(0.1, north_m=500.0, east_m=-300.0))
    assert abs(state.x - 500.0) < 1.0 and abs(state.y + 300.0) < 1.0
    assert sum(nav.rejections.values()) == 0
