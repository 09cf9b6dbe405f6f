"""Cart-pole swing-up with PILCO (Deisenroth's MATLAB settings): prints trials until success.

    python examples/cartpole.py [--trials 15] [--seed 1] [--maxiter 150]

Settings as in PILCO's ``scenarios/cartPole/settings_cp.m``: dt 0.1 s, horizon 40 (4 s), u_max 10 N,
x0 ~ N(0, 0.1^2 I), 10 RBF centres squashed by gSat, one random episode, cost width 0.25 m on the pole
tip, target upright (theta = pi), measurement noise std 0.01. State [x, dx, dtheta, theta]; theta is an angle
(the policy and the model see sin/cos of it). Success: the pole tip stays within 0.2 m of the upright target
for the last second of an episode.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _swingup import RK4Env, main

from hil.pilco import GPFitConfig, PilcoConfig

L_POLE, M_POLE, M_CART, FRICTION, G = 0.5, 0.5, 0.5, 0.1, 9.82
DT, HORIZON, U_MAX, WIDTH = 0.1, 40, 10.0, 0.25


def cartpole_rhs(z: np.ndarray, f: float) -> np.ndarray:
    """Time derivative of [x, dx, dtheta, theta] under cart force f (N) (MATLAB cartPole/dynamics.m)."""
    _, dx, dth, th = z
    s, c = np.sin(th), np.cos(th)
    m, mc, ell = M_POLE, M_CART, L_POLE
    ddx = (2 * m * ell * dth**2 * s + 3 * m * G * s * c + 4 * f - 4 * FRICTION * dx) / (4 * (mc + m) - 3 * m * c**2)
    ddth = (-3 * m * ell * dth**2 * s * c - 6 * (mc + m) * G * s - 6 * (f - FRICTION * dx) * c) / (
        4 * ell * (m + mc) - 3 * m * ell * c**2
    )
    return np.array([dx, ddx, ddth, dth])


def make_env(seed: int) -> RK4Env:
    """The cart-pole, pole hanging down, observed with noise std 0.01."""
    return RK4Env(cartpole_rhs, 4, dt=DT, u_max=U_MAX, init_std=0.1, seed=seed)


def tip_distance(states: np.ndarray) -> np.ndarray:
    """Distance (m) of the pole tip from its upright position above x = 0."""
    x, th = states[:, 0], states[:, 3]
    return np.hypot(x + L_POLE * np.sin(th), L_POLE * (np.cos(th) + 1.0))


def config(seed: int = 1, maxiter: int = 100) -> PilcoConfig:
    """PILCO settings of the swing-up; the cost lives in z = [x, dx, dth, th, sin th, cos th]."""
    w = np.zeros((6, 6))
    w[np.ix_([0, 4], [0, 4])] = np.outer([1.0, L_POLE], [1.0, L_POLE])
    w[5, 5] = L_POLE**2
    return PilcoConfig(
        state_dim=4,
        action_dim=1,
        horizon=HORIZON,
        dt=DT,
        u_max=np.array([U_MAX]),
        init_mean=np.zeros(4),
        init_cov=0.1**2 * np.eye(4),
        cost_target=np.array([0.0, 0.0, 0.0, np.pi]),
        cost_weights=w / WIDTH**2,
        angle_indices=(3,),
        policy_kind="rbf",
        n_centres=10,
        policy_lengthscales=np.array([1.0, 1.0, 1.0, 0.7, 0.7]),
        # MATLAB's gSat: with the sine squash (seed 1) the actual cost of trials 2-4 stayed 34-35
        policy_squash="sat",
        # FITC above 250 points keeps each policy gradient ~0.5 s (MATLAB: FITC with 300 inducing points)
        gp=GPFitConfig(restarts=1, maxiter=150, sparse_threshold=250, n_inducing=200),
        policy_maxiter=maxiter,
        seed=seed,
    )


def success(states: np.ndarray) -> bool:
    """The tip stays within 0.2 m of the target over the last second (10 steps)."""
    return bool(np.all(tip_distance(states[-10:]) < 0.2))


if __name__ == "__main__":
    main(__doc__, make_env, config, tip_distance, success, horizon=HORIZON, dt=DT)
