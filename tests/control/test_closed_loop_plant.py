"""The tuned baselines close the loop on the SIL plant (noise-free, one run each): a regression
check of the gains in the scenario files. The full study is benchmarks/tune_pid.py."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.navstate import NavState
from hil.scenario import load_scenario

plant_module = pytest.importorskip("sim.plant")


def fly(name: str, kind: str = "pid") -> tuple[float | None, np.ndarray, list[float]]:
    """Arrival time (s) or None, true eta per step, distances to the LOS point (path only)."""
    sc = load_scenario(name)
    plant = plant_module.Plant()
    plant.reset(eta=sc.start.eta, nu=sc.start.nu)
    ctl = sc.make_controller(kind)
    duration = sc.duration_s("test")
    etas, dists = [], []
    for k in range(round(duration / sc.dt_s)):
        t = k * sc.dt_s
        s = plant.state
        cmd = ctl(t, NavState.from_eta_nu(s.eta, s.nu))
        etas.append(s.eta)
        info = ctl.internals()
        if "p_d.x" in info:
            dists.append(math.dist(s.eta[:3], (info["p_d.x"], info["p_d.y"], info["p_d.z"])))
        if ctl.done:
            return t, np.array(etas), dists
        plant.apply(cmd)
        plant.advance(sc.dt_s)
    return None, np.array(etas), dists


def test_waypoint_pid_reaches_both_targets_near_the_kinematic_bound() -> None:
    arrival, etas, _ = fly("waypoint")
    assert arrival is not None and arrival < 125.0  # ~112 s is the bound at 1.2 m/s
    assert np.abs(etas[:, 4]).max() < math.radians(40.0)


def test_depth_pid_holds_five_metres() -> None:
    arrival, etas, _ = fly("depth")
    assert arrival is not None and arrival < 125.0
    settled = etas[round(30.0 / 0.2):, 2]
    assert np.abs(settled - 5.0).max() < 0.5


def test_los_pid_tracks_the_helix() -> None:
    _, _, dists = fly("path")
    assert math.sqrt(np.mean(np.square(dists))) < 1.5  # paper's LOS-PID: 1.214 m (with noise)
