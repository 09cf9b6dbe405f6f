"""Sensor noise and injected faults, observed through the plant's telemetry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_iface.messages import ActuatorCommand
from sim.faults import Fault, FaultSchedule
from sim.plant import Plant
from sim.sensors import SensorConfig


def _series(plant: Plant, n: int, period: float = 0.1) -> list:
    out = []
    for _ in range(n):
        plant.advance(period)
        out.append(plant.measure())
    return out


@pytest.mark.parametrize("variance", [0.005, 0.001])
def test_noise_has_the_configured_variance(variance: float) -> None:
    params_neutral = None
    p = Plant(params_neutral, sensors=SensorConfig.uniform(variance), seed=3)
    p.reset(eta=[0, 0, 30, 0, 0, 0])
    errors = {"depth": [], "yaw": [], "u": [], "north": []}
    for _ in range(2000):
        p.advance(0.05)
        tel, s = p.measure(), p.state
        errors["depth"].append(tel.depth_m - s.eta[2])
        errors["yaw"].append(tel.yaw_rad - s.eta[5])
        errors["u"].append(tel.u_m_s - s.nu[0])
        errors["north"].append(tel.north_m - s.eta[0])
    for name, e in errors.items():
        # 2000 samples: the sample variance is within ~10 % (3.2 sigma) of the truth.
        assert np.var(e) == pytest.approx(variance, rel=0.1), name
        assert abs(np.mean(e)) < 4 * math.sqrt(variance / 2000), name


def test_position_fix_period() -> None:
    p = Plant(sensors=SensorConfig(position_period_s=1.0))
    fixes = [t.north_m is not None for t in _series(p, 50)]
    assert sum(fixes) == 5


def test_sensor_dropout_nan_and_freeze() -> None:
    faults = FaultSchedule([
        Fault("dropout", "dvl", 1.0, 2.0),
        Fault("nan", "depth", 2.0, 3.0),
        Fault("freeze", "attitude", 3.0, 4.0),
    ])
    p = Plant(sensors=SensorConfig.uniform(0.001), faults=faults, seed=1)
    p.reset(eta=[0, 0, 5, 0, 0, 0])
    tel = {round(t.time_s, 2): t for t in _series(p, 50)}
    assert tel[0.5].u_m_s is not None and tel[1.5].u_m_s is None and tel[2.5].u_m_s is not None
    assert math.isnan(tel[2.5].depth_m) and tel[2.5].non_finite_fields() == ["depth_m"]
    assert math.isfinite(tel[3.5].depth_m)
    assert tel[3.2].yaw_rad == tel[3.9].yaw_rad == tel[3.0].yaw_rad, "frozen attitude repeats"
    assert tel[4.1].yaw_rad != tel[3.9].yaw_rad


def test_telemetry_dropout_and_delay() -> None:
    faults = FaultSchedule([Fault("dropout", "telemetry", 1.0, 2.0), Fault("delay", "telemetry", 3.0, 5.0, 0.5)])
    p = Plant(faults=faults)
    out = _series(p, 60)
    times = [(round(i * 0.1 + 0.1, 2), None if t is None else round(t.time_s, 2)) for i, t in enumerate(out)]
    lookup = dict(times)
    assert lookup[1.5] is None, "dropout: nothing"
    assert lookup[0.9] == 0.9
    assert lookup[4.0] == 3.5, "delayed by 0.5 s, with its own time stamp"
    assert lookup[5.5] == 5.5, "after the delay, on time again"
    stamps = [s for _, s in times if s is not None]
    assert stamps == sorted(stamps), "never out of order"


def test_stuck_actuator_ignores_commands() -> None:
    p = Plant(faults=FaultSchedule([Fault("stuck", "rudder", 1.0)]))
    p.apply(ActuatorCommand(1000, 0.1, 0.0))
    p.advance(1.0)
    held = p.state.rudder_rad
    p.apply(ActuatorCommand(1000, -0.2, 0.1))
    p.advance(2.0)
    assert p.state.rudder_rad == pytest.approx(held)
    assert p.state.elevator_rad == pytest.approx(0.1, abs=1e-3), "the others still move"
    assert "stuck:rudder" in p.active_faults()


def test_stuck_at_a_forced_value() -> None:
    p = Plant(faults=FaultSchedule([Fault.parse("stuck:elevator=0.2@0.5")]))
    p.advance(1.0)
    assert p.state.elevator_rad == pytest.approx(0.2)
