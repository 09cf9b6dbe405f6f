"""Pendulum swing-up with PILCO (Deisenroth's MATLAB settings): prints trials until success.

    python examples/pendulum.py [--trials 15] [--seed 1] [--maxiter 150] [--init-std 0.1] [--variant matlab]

Settings as in PILCO's ``scenarios/pendulum``: a 1 kg, 1 m rod with friction 0.01, torque limit
2.5 N m (too weak to lift it in one go: it must pump), dt 0.1 s, horizon 40 (4 s), x0 ~ N(0, 0.1^2 I)
hanging down, 10 RBF centres with the gSat squash, one random episode, cost width 0.5 m on the tip,
target upright (theta = pi), measurement noise std 0.01. State [dtheta, theta]; theta is an angle
(the policy and the model see its sin and cos). Success: the tip stays within 0.2 m of the upright
target over the last second of an episode. ``--variant heavy`` changes the physical constants
(see ``VARIANTS``); exits 1 if no episode succeeded.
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
DT, HORIZON, WIDTH = 0.1, 40, 0.5


@dataclass(frozen=True)
class Pendulum:
    """A rod of ``mass`` kg and ``length`` m pivoting at one end, viscous ``friction`` (N m s),
    torque limited to ``u_max`` N m."""

    mass: float = 1.0
    length: float = 1.0
    friction: float = 0.01
    u_max: float = 2.5

    def rhs(self, z: np.ndarray, u: float) -> np.ndarray:
        """Time derivative of [dtheta, theta] under torque u (N m) (MATLAB pendulum/dynamics.m)."""
        dth, th = z
        ml = self.mass * self.length
        ddth = (u - self.friction * dth - ml * G * np.sin(th) / 2) / (ml * self.length / 3)
        return np.array([ddth, dth])

    def tip_distance(self, states: np.ndarray) -> np.ndarray:
        """Distance (m) of the rod's tip from its upright position."""
        th = states[:, 1]
        return np.hypot(self.length * np.sin(th), self.length * (np.cos(th) + 1.0))


#: "matlab": PILCO's own constants; "heavy": a heavier, shorter rod with more friction and a
#: torque limit that still cannot hold it out horizontally (m g l / 2 = 5.9 N m > 3 N m).
VARIANTS = {"matlab": Pendulum(), "heavy": Pendulum(mass=1.5, length=0.8, friction=0.05, u_max=3.0)}


def config(seed: int = 1, maxiter: int = 150, init_std: float = 0.1, system: Pendulum = Pendulum()) -> PilcoConfig:
    """PILCO settings; the cost lives in z = [dth, th, sin th, cos th] (tip: l sin th, -l cos th)."""
    w = np.zeros((4, 4))
    w[2, 2] = w[3, 3] = system.length**2
    return PilcoConfig(
        state_dim=2,
        action_dim=1,
        horizon=HORIZON,
        dt=DT,
        u_max=np.array([system.u_max]),
        init_mean=np.zeros(2),
        init_cov=init_std**2 * np.eye(2),
        cost_target=np.array([0.0, np.pi]),
        cost_weights=w / WIDTH**2,
        angle_indices=(1,),
        policy_kind="rbf",
        policy_squash="sat",
        n_centres=10,
        gp=GPFitConfig(restarts=1, maxiter=150, sparse_threshold=300, n_inducing=200),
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
        name=f"pendulum/{variant}",
        make_env=lambda seed, std: RK4Env(system.rhs, 2, dt=DT, u_max=system.u_max, init_std=std, seed=seed),
        make_config=lambda seed, maxiter, std: config(seed, maxiter, std, system),
        tip_distance=system.tip_distance,
        horizon=HORIZON,
        dt=DT,
    )


if __name__ == "__main__":
    sys.exit(main(__doc__, {v: problem(v) for v in VARIANTS}))
