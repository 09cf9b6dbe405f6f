"""Transitions (x, u, x_next) from any source: simulated episodes, logged dives, arbitrary triples.

States are whatever vector the policy acts on (raw states or derived features such as tracking
errors); the caller converts before adding. The model learns ``x_next - x``.
"""

from __future__ import annotations

import numpy as np

from hil.pilco.errors import DatasetError
from hil.pilco.policy_file import augment


class Dataset:
    """Growing set of transitions of a D-state, F-action system."""

    def __init__(self, state_dim: int, action_dim: int) -> None:
        if state_dim < 1 or action_dim < 1:
            raise DatasetError("state_dim and action_dim must be >= 1")
        self.state_dim = int(state_dim)
        self.action_dim = int(action_dim)
        self._x: list[np.ndarray] = []
        self._u: list[np.ndarray] = []
        self._xn: list[np.ndarray] = []
        self.n_episodes = 0

    def _check(self, name: str, a: np.ndarray, cols: int, rows: int | None = None) -> np.ndarray:
        a = np.asarray(a, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != cols or (rows is not None and a.shape[0] != rows):
            want = f"({rows if rows is not None else 'N'}, {cols})"
            raise DatasetError(f"{name} must have shape {want}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise DatasetError(f"{name} holds NaN or inf")
        return a

    def add_transitions(self, x: np.ndarray, u: np.ndarray, x_next: np.ndarray) -> None:
        """Add N triples: x (N, D), u (N, F), x_next (N, D).

        Raises:
            DatasetError: shapes disagree or values are not finite.
        """
        x = self._check("x", x, self.state_dim)
        u = self._check("u", u, self.action_dim, x.shape[0])
        xn = self._check("x_next", x_next, self.state_dim, x.shape[0])
        self._x.append(x)
        self._u.append(u)
        self._xn.append(xn)

    def add_episode(self, states: np.ndarray, actions: np.ndarray) -> None:
        """Add an episode: states (T + 1, D) visited, actions (T, F) applied between them.

        Raises:
            DatasetError: shapes disagree (T + 1 states for T actions) or values are not finite.
        """
        s = self._check("states", states, self.state_dim)
        if s.shape[0] < 2:
            raise DatasetError("an episode needs at least 2 states")
        a = self._check("actions", actions, self.action_dim, s.shape[0] - 1)
        self.add_transitions(s[:-1], a, s[1:])
        self.n_episodes += 1

    def __len__(self) -> int:
        return int(sum(x.shape[0] for x in self._x))

    @property
    def states(self) -> np.ndarray:
        """(N, D) states x."""
        return np.concatenate(self._x) if self._x else np.zeros((0, self.state_dim))

    @property
    def actions(self) -> np.ndarray:
        """(N, F) actions u."""
        return np.concatenate(self._u) if self._u else np.zeros((0, self.action_dim))

    @property
    def next_states(self) -> np.ndarray:
        """(N, D) successor states x_next."""
        return np.concatenate(self._xn) if self._xn else np.zeros((0, self.state_dim))

    def model_data(
        self, angle_indices: tuple[int, ...] = (), dynamics_inputs: tuple[int, ...] | None = None,
        outputs: tuple[int, ...] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """GP training data: inputs ``[z[dynamics_inputs], u]`` (N, Din + F), targets ``x_next - x`` (N, E)
        of the states ``outputs``.

        ``z = [x, sin x_a, cos x_a]``; ``dynamics_inputs`` defaults to all of z, ``outputs`` to all states.
        """
        x = self.states
        z = augment(x, angle_indices)
        idx = list(range(z.shape[1])) if dynamics_inputs is None else list(dynamics_inputs)
        y = self.next_states - x
        if outputs is not None:  # C order as before: numpy's reductions over it round by layout
            y = np.ascontiguousarray(y[:, list(outputs)])
        return np.hstack([z[:, idx], self.actions]), y
