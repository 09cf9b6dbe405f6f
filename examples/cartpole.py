"""Cart-pole swing-up with PILCO (Deisenroth's MATLAB settings): prints trials until success.

    python examples/cartpole.py [--trials 15] [--seed 1] [--maxiter 150] [--init-std 0.1] [--variant matlab]

Settings as in PILCO's ``scenarios/cartPole/settings_cp.m``: dt 0.1 s, horizon 40 (4 s), u_max 10 N,
x0 ~ N(0, 0.1^2 I), 100 RBF centres squashed by gSat, one random episode, cost width 0.25 m on the pole
tip, target upright (theta = pi), measurement noise std 0.01. State [x, dx, dtheta, theta]; theta is an angle
(the policy and the model see sin/cos of it). Success: the pole tip stays within 0.2 m of the upright target
for the last second of an episode. ``--variant long`` changes the physical constants (see ``VARIANTS``);
exits 1 if no episode succeeded.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _swingup import RK4Env, SwingUp, main

from hil.pilco import GPFitConfig, PilcoConfig

G = 9.82
DT, HORIZON, WIDTH = 0.1, 40, 0.25


@dataclass(frozen=True)
class CartPole:
    """A pole of ``m_pole`` kg and ``l_pole`` m on a cart of ``m_cart`` kg with ``friction`` (N s/m),
    force limited to ``u_max`` N."""

    l_pole: float = 0.5
    m_pole: float = 0.5
    m_cart: float = 0.5
    friction: float = 0.1
    u_max: float = 10.0

    def rhs(self, z: np.ndarray, f: float) -> np.ndarray:
        """Time derivative of [x, dx, dtheta, theta] under cart force f (N) (MATLAB cartPole/dynamics.m)."""
        _, dx, dth, th = z
        s, c = np.sin(th), np.cos(th)
        m, mc, ell, b = self.m_pole, self.m_cart, self.l_pole, self.friction
        ddx = (2 * m * ell * dth**2 * s + 3 * m * G * s * c + 4 * f - 4 * b * dx) / (4 * (mc + m) - 3 * m * c**2)
        ddth = (-3 * m * ell * dth**2 * s * c - 6 * (mc + m) * G * s - 6 * (f - b * dx) * c) / (
            4 * ell * (m + mc) - 3 * m * ell * c**2
        )
        return np.array([dx, ddx, ddth, dth])

    def tip_distance(self, states: np.ndarray) -> np.ndarray:
        """Distance (m) of the pole tip from its upright position above x = 0."""
        x, th = states[:, 0], states[:, 3]
        return np.hypot(x + self.l_pole * np.sin(th), self.l_pole * (np.cos(th) + 1.0))


#: "matlab": PILCO's own constants; "long": a longer, lighter pole on a heavier cart with more
#: friction.
VARIANTS = {"matlab": CartPole(), "long": CartPole(l_pole=0.6, m_pole=0.4, m_cart=0.7, friction=0.2)}


def config(seed: int = 1, maxiter: int = 100, init_std: float = 0.1, system: CartPole = CartPole()) -> PilcoConfig:
    """PILCO settings of the swing-up; the cost lives in z = [x, dx, dth, th, sin th, cos th]."""
    ell = system.l_pole
    w = np.zeros((6, 6))
    w[np.ix_([0, 4], [0, 4])] = np.outer([1.0, ell], [1.0, ell])
    w[5, 5] = ell**2
    return PilcoConfig(
        state_dim=4,
        action_dim=1,
        horizon=HORIZON,
        dt=DT,
        u_max=np.array([system.u_max]),
        init_mean=np.zeros(4),
        init_cov=init_std**2 * np.eye(4),
        cost_target=np.array([0.0, 0.0, 0.0, np.pi]),
        cost_weights=w / WIDTH**2,
        angle_indices=(3,),
        policy_kind="rbf",
        # 100 as in the run saved with PILCO's first public commit (settings_cp.m of V0.9 says 10):
        # with ten the search sat in a partial swing on 3 of 5 seeds (docs/learning.md, "The PILCO
        # library on its own")
        n_centres=100,
        policy_lengthscales=np.array([1.0, 1.0, 1.0, 0.7, 0.7]),
        # MATLAB's gSat: with the sine squash (seed 1) the actual cost of trials 2-4 stayed 34-35
        policy_squash="sat",
        # FITC above 200 points with 200 inducing points (MATLAB: FITC with 300 inducing points)
        gp=GPFitConfig(restarts=1, maxiter=150, sparse_threshold=200, n_inducing=200),
        # one compiled shape per episode's worth of data (40 points) instead of the library's fixed
        # capacity: an evaluation costs ~n^2, and the persistent compilation cache pays each shape
        # once per machine, not once per run
        model_capacity=0,
        pad_step=HORIZON,
        policy_maxiter=maxiter,
        seed=seed,
    )


def problem(variant: str = "matlab") -> SwingUp:
    """The swing-up of one variant."""
    system = VARIANTS[variant]
    return SwingUp(
        name=f"cartpole/{variant}",
        make_env=lambda seed, std: RK4Env(system.rhs, 4, dt=DT, u_max=system.u_max, init_std=std, seed=seed),
        make_config=lambda seed, maxiter, std: config(seed, maxiter, std, system),
        tip_distance=system.tip_distance,
        horizon=HORIZON,
        dt=DT,
    )


if __name__ == "__main__":
    sys.exit(main(__doc__, {v: problem(v) for v in VARIANTS}))
