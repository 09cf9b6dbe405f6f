"""Synthetic episodes for the log tests: a 10 Hz dive with known values on every topic."""

from __future__ import annotations

import math
import pathlib
from typing import Any

from firmware_iface.link import LinkHealth
from firmware_iface.messages import ActuatorCommand, ArmState, Telemetry, VehicleStatus
from hil.logs import EpisodeLogWriter

DT_S = 0.1
DEPTH_TARGET_M = 5.0
HEADING_TARGET_RAD = 0.5

METADATA: dict[str, Any] = {
    "scenario": "depth_heading_step",
    "controller": {"name": "pid", "hash": "sha256:0f3a"},
    "envelope": {"max_depth_m": 20.0, "max_pitch_rad": 0.5, "enabled": True},
    "seed": 1234,
    "link_url": "sil://?seed=1234",
    "targets": {"z": DEPTH_TARGET_M, "psi": HEADING_TARGET_RAD},
    "notes": None,
    "gains": [1.5, 0.25, 0.0],
}


def state_at(i: int) -> dict[str, float]:
    """A smooth synthetic navigation state at tick i (depth and heading converge to targets)."""
    t = i * DT_S
    z = DEPTH_TARGET_M * (1.0 - math.exp(-t / 3.0))
    psi = HEADING_TARGET_RAD * (1.0 - math.exp(-t / 2.0))
    return {
        "x": 1.5 * t, "y": 0.2 * t, "z": z,
        "phi": 0.01 * math.sin(t), "theta": -0.05 * math.exp(-t / 3.0), "psi": psi,
        "u": 1.5, "v": 0.0, "w": DEPTH_TARGET_M / 3.0 * math.exp(-t / 3.0),
        "p": 0.0, "q": 0.0, "r": HEADING_TARGET_RAD / 2.0 * math.exp(-t / 2.0),
    }


def telemetry_at(i: int) -> Telemetry:
    """Raw telemetry at tick i; a position fix every 10th tick, a NaN depth at tick 7."""
    s = state_at(i)
    fix = i % 10 == 0
    return Telemetry(
        time_s=100.0 + i * DT_S,
        depth_m=math.nan if i == 7 else s["z"] + 0.01,
        roll_rad=s["phi"], pitch_rad=s["theta"], yaw_rad=s["psi"],
        p_rad_s=s["p"], q_rad_s=s["q"], r_rad_s=s["r"],
        u_m_s=s["u"], v_m_s=s["v"], w_m_s=s["w"],
        north_m=s["x"] if fix else None, east_m=s["y"] if fix else None,
        propeller_rpm=1500.0, rudder_rad=-0.05, elevator_rad=0.1,
    )


def command_at(i: int, applied: bool) -> ActuatorCommand:
    elevator = 0.5 if not applied else 0.3  # the envelope clips the elevator at 0.3 rad
    return ActuatorCommand(1500.0, -0.05 * math.exp(-i * DT_S), elevator if i < 20 else 0.1, i * DT_S)


def write_episode(path: pathlib.Path, n_ticks: int = 100, *, results: bool = True, **writer_kw: Any) -> pathlib.Path:
    """Write a synthetic episode of ``n_ticks`` 10 Hz ticks with every topic filled."""
    with EpisodeLogWriter(path, METADATA, **writer_kw) as log:
        for i in range(n_ticks):
            t = i * DT_S
            s = state_at(i)
            log.telemetry_raw(t, telemetry_at(i))
            log.telemetry_filtered(t, {**s, "P_diag": [0.1] * 12})
            log.command_requested(t, command_at(i, applied=False))
            log.command_applied(t, command_at(i, applied=True))
            log.controller_internals(t, {"z_ref": DEPTH_TARGET_M, "e_z": DEPTH_TARGET_M - s["z"],
                                         "cost": 1.0 - math.exp(-t), "pid": {"integral": 0.01 * i}})
            log.loop_timing(t, {"period_s": DT_S, "jitter_s": 1e-4 * (i % 3), "compute_s": 2e-3})
            log.pose(t, s["x"], s["y"], s["z"], s["phi"], s["theta"], s["psi"])
            if i % 10 == 0:
                log.link_health(t, LinkHealth(True, 0.05, {"telemetry": 10.0}, rx_count=i, tx_count=i))
                log.vehicle_status(t, VehicleStatus(t, ArmState.ARMED, faults=("stuck:rudder",) if i == 50 else ()))
            if i < 20:
                log.event(t, "warning", "envelope.elevator_clip", "elevator clipped to 0.3 rad",
                          {"requested_rad": 0.5, "applied_rad": 0.3})
        log.event((n_ticks - 1) * DT_S, "info", "episode.end", "episode finished", {})
        if results:
            log.set_results({"rmse_depth_m": 0.42, "cost": 12.5, "success": True})
    return path
