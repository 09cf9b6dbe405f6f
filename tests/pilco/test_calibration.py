"""The held-out calibration check: an episode's cost predicted without its own transitions."""

from __future__ import annotations

import numpy as np
import pytest

from hil.pilco.calibration import predict_held_out
from hil.pilco.errors import ConfigError
from hil.pilco.trials import run_pilco
from tests.pilco.test_learner import PointMass, _config


def test_a_held_out_episode_is_predicted_near_its_flown_cost_and_less_surely_than_a_seen_one() -> None:
    learner = run_pilco(PointMass(1), _config(), n_trials=2, n_random=1)
    last = learner.history[-1]
    n, h = len(learner.dataset), last.states.shape[0] - 1
    rows = np.arange(n - h, n)  # the last trial's transitions come last
    args = (last.opt.params, last.states[0], last.episode_cost)
    held = predict_held_out(learner, rows, *args, name="trial 2")
    seen = predict_held_out(learner, np.array([], int), *args, name="trial 2, seen")
    assert held.name == "trial 2" and held.flown == last.episode_cost
    assert abs(held.predicted - held.flown) < 0.25 * held.flown, held
    assert held.predicted_std > seen.predicted_std and held.predicted != seen.predicted
    # conditioned on the random episode only, the model knows less of where the policy flies
    blind = predict_held_out(learner, np.arange(h, n), *args, name="only the random episode")
    assert blind.predicted_std > held.predicted_std
    assert held.as_dict()["z"] == pytest.approx((held.flown - held.predicted) / held.predicted_std)


def test_holding_out_every_transition_is_a_config_error() -> None:
    learner = run_pilco(PointMass(1), _config(), n_trials=1, n_random=1)
    last = learner.history[-1]
    with pytest.raises(ConfigError, match="leave some transitions"):
        predict_held_out(learner, np.arange(len(learner.dataset)), last.opt.params, last.states[0], 1.0, name="all")
