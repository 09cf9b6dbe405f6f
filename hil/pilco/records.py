"""What the learner exchanges with the outside: the environment protocol and one trial's record."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from hil.pilco.optimise import PolicyOptResult


class Environment(Protocol):
    """What the learner needs from a system: a reset to the initial-state distribution and a step."""

    def reset(self) -> np.ndarray:
        """Start an episode; return the state (D,)."""
        ...

    def step(self, action: np.ndarray) -> np.ndarray:
        """Apply action (F,) for one time step; return the next state (D,)."""
        ...


@dataclass
class TrialRecord:
    """One PILCO iteration: model fit, policy improvement, and the episode run with the new policy."""

    trial: int
    n_points: int
    model_kind: str
    fit_seconds: float
    opt: PolicyOptResult
    states: np.ndarray | None = None
    actions: np.ndarray | None = None
    episode_cost: float | None = None
    numerics: dict[str, int] = field(default_factory=dict)


def new_numerics() -> dict[str, int]:
    """Zeroed counts of :attr:`PilcoLearner.numerics <hil.pilco.learner.PilcoLearner>`."""
    return {"gp_fit_retries": 0, "gp_nonfinite_evidence": 0, "policy_nonfinite_points": 0, "rollout_retries": 0}
