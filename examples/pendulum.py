"""Pendulum swing-up with PILCO (Deisenroth's MATLAB settings): prints trials until success.

    python examples/pendulum.py [--trials 15] [--seed 1] [--maxiter 150]

Settings as in PILCO's ``scenarios/pendulum``: a 1 kg, 1 m rod with friction 0.01, torque limit
2.5 N m (too weak to lift it in one go: it must pump), dt 0.1 s, horizon 40 (4 s), x0 ~ N(0, 0.1^2 I)
hanging down, 10 RBF centres with the gSat squash, one random episode, cost width 0.5 m on the tip,
target upright (theta = pi), measurement noise std 0.01. State [dtheta, theta]; theta is an angle
(the policy and the model see its sin and cos). Success: the tip stays within 0.2 m of the upright
target over the last second of an episode.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _swingup import RK4Env, main

from hil.pilco import GPFitConfig, PilcoConfig

MASS, LENGTH, FRICTION, G = 1.0, 1.0, 0.01, 9.82
DT, HORIZON, U_MAX, WIDTH = 0.1, 40, 2.5, 0.5


def pendulum_rhs(z: np.ndarray, u: float) -> np.ndarray:
    """Time derivative of [dtheta, theta] under torque u (N m) (MATLAB pendulum/dynamics.m)."""
    dth, th = z
    ddth = (u - FRICTION * dth - MASS * G * LENGTH * np.sin(th) / 2) / (MASS * LENGTH**2 / 3)
    return np.array([ddth, dth])


def make_env(seed: int) -> RK4Env:
    """The pendulum, hanging down, observed with noise std 0.01."""
    return RK4Env(pendulum_rhs, 2, dt=DT, u_max=U_MAX, init_std=0.1, seed=seed)


def tip_distance(states: np.ndarray) -> np.ndarray:
    """Distance (m) of the rod's tip from its upright position."""
    th = states[:, 1]
    return np.hypot(LENGTH * np.sin(th), LENGTH * (np.cos(th) + 1.0))


def config(seed: int = 1, maxiter: int = 150) -> PilcoConfig:
    """PILCO settings; the cost lives in z = [dth, th, sin th, cos th] (tip: l sin th, -l cos th)."""
    w = np.zeros((4, 4))
    w[2, 2] = w[3, 3] = LENGTH**2
    return PilcoConfig(
        state_dim=2,
        action_dim=1,
        horizon=HORIZON,
        dt=DT,
        u_max=np.array([U_MAX]),
        init_mean=np.zeros(2),
        init_cov=0.1**2 * np.eye(2),
        cost_target=np.array([0.0, np.pi]),
        cost_weights=w / WIDTH**2,
        angle_indices=(1,),
        policy_kind="rbf",
        policy_squash="sat",
        n_centres=10,
        gp=GPFitConfig(restarts=1, maxiter=150, sparse_threshold=300, n_inducing=200),
        policy_maxiter=maxiter,
        seed=seed,
    )


def success(states: np.ndarray) -> bool:
    """The tip stays within 0.2 m of the target over the last second (10 steps)."""
    return bool(np.all(tip_distance(states[-10:]) < 0.2))


if __name__ == "__main__":
    main(__doc__, make_env, config, tip_distance, success, horizon=HORIZON, dt=DT)
