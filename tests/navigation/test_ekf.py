"""The navigation filter against SIL ground truth."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_iface.messages import ActuatorCommand, Telemetry
from hil.navigation.ekf import NavigationError, NavigationFilter, NavNoise
from sim.plant import Plant
from sim.sensors import SensorConfig


def _errors(variance: float, seed: int, position_period_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    plant = Plant(sensors=SensorConfig(*(variance,) * 5, position_period_s), seed=seed)
    plant.reset(eta=[0, 0, 5, 0, 0, 0.7], nu=[1, 0, 0, 0, 0, 0])
    nav = NavigationFilter(NavNoise.uniform(variance))
    nav.initialise(0.0, plant.measure())
    raw, filtered = [], []
    for k in range(900):
        s = plant.state
        # A turning, pitch-held run: the filter must follow a manoeuvre, not a still vehicle.
        elevator = float(np.clip(2 * s.eta[4] + s.nu[4], -0.26, 0.26))
        plant.apply(ActuatorCommand(2500, 0.12 * math.sin(0.02 * k), elevator))
        plant.advance(0.1)
        tel = plant.measure()
        est = nav.update(plant.time_s, tel)
        s = plant.state
        truth = np.r_[s.eta, s.nu]
        reading = np.array([np.nan if tel.north_m is None else tel.north_m, np.nan if tel.east_m is None else tel.east_m,
                            tel.depth_m, tel.roll_rad, tel.pitch_rad, tel.yaw_rad, tel.u_m_s, tel.v_m_s, tel.w_m_s,
                            tel.p_rad_s, tel.q_rad_s, tel.r_rad_s])
        e_f, e_r = est.to_array() - truth, reading - truth
        for e in (e_f, e_r):
            e[[3, 5]] = (e[[3, 5]] + np.pi) % (2 * np.pi) - np.pi
        filtered.append(e_f)
        raw.append(e_r)
    return np.array(raw)[100:], np.array(filtered)[100:]


@pytest.mark.parametrize("variance", [0.005, 0.001])
def test_filtered_error_is_clearly_below_raw_sensor_error(variance: float) -> None:
    raw, filtered = _errors(variance, seed=4)
    rms_raw = np.sqrt(np.nanmean(raw**2, axis=0))
    rms_fil = np.sqrt(np.mean(filtered**2, axis=0))
    # Pose (position, depth, attitude): under half the raw error (measured: 0.26-0.43).
    # Velocities and rates, which only a random walk models: under 75 % (measured: 0.45-0.68).
    assert np.all(rms_fil[:6] < 0.5 * rms_raw[:6]), (rms_fil, rms_raw)
    assert np.all(rms_fil[6:] < 0.75 * rms_raw[6:]), (rms_fil, rms_raw)


def test_position_between_sparse_fixes_is_dead_reckoned() -> None:
    raw, filtered = _errors(0.005, seed=5, position_period_s=5.0)
    horizontal = np.hypot(filtered[:, 0], filtered[:, 1])
    assert np.sqrt(np.mean(horizontal**2)) < 0.3, "DVL + heading carry the position between fixes 5 s apart"


def test_missing_readings_are_skipped_and_nan_is_refused() -> None:
    nav = NavigationFilter()
    with pytest.raises(NavigationError):
        nav.update(0.1, Telemetry(0.1, depth_m=1.0))
    nav.initialise(0.0, Telemetry(0.0, depth_m=2.0, roll_rad=0.0, pitch_rad=0.0, yaw_rad=0.0))
    state = nav.update(0.1, Telemetry(0.1, depth_m=2.0))
    assert state.z == pytest.approx(2.0, abs=0.01)
    with pytest.raises(NavigationError, match="depth_m"):
        nav.update(0.2, Telemetry(0.2, depth_m=math.nan))
    with pytest.raises(NavigationError, match="backwards"):
        nav.update(0.05, None)
    assert np.all(np.isfinite(nav.covariance_diag)), "a refused reading does not poison the filter"
