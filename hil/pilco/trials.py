"""PILCO's whole loop on an environment: random episodes, then fit -> improve -> run, per trial."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hil.pilco.config import PilcoConfig
from hil.pilco.dataset import Dataset
from hil.pilco.learner import Environment, PilcoLearner, TrialRecord


def run_pilco(
    env: Environment,
    config: PilcoConfig,
    n_trials: int,
    *,
    n_random: int = 1,
    success: Callable[[np.ndarray], bool] | None = None,
    callback: Callable[[TrialRecord], None] | None = None,
    dataset: Dataset | None = None,
) -> PilcoLearner:
    """The whole loop: ``n_random`` random episodes, then up to ``n_trials`` PILCO iterations.

    Stops early when ``success(states)`` is true for an episode; ``callback`` sees every trial.
    """
    learner = PilcoLearner(config, dataset)
    for _ in range(n_random):
        learner.collect(env, random=True)
    for _ in range(n_trials):
        rec = learner.iterate(env)
        if callback is not None:
            callback(rec)
        if success is not None and rec.states is not None and success(rec.states):
            break
    return learner
