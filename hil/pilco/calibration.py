"""How well the model predicts what it has not seen: the cost of a flown episode, predicted by the
model conditioned on every transition but that episode's.

The hyperparameters stay those fitted on everything: conditioning, not fitting, is held out, so a
check is one Cholesky and one forward rollout in the shapes already compiled. A flown cost far
outside the predicted spread means an overconfident model, visible before its policy flies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hil.pilco.errors import ConfigError
from hil.pilco.learner import PilcoLearner
from hil.pilco.optimise import predict_trajectory
from hil.pilco.policy import Params


@dataclass(frozen=True)
class HeldOutPrediction:
    """The predicted summed cost of a held-out episode (mean, std) and the cost it flew."""

    name: str
    predicted: float
    predicted_std: float
    flown: float

    @property
    def z(self) -> float:
        """(flown - predicted) / predicted std: |z| well above 2 is an overconfident model."""
        return (self.flown - self.predicted) / max(self.predicted_std, 1e-9)

    def as_dict(self) -> dict[str, float | str]:
        return {"name": self.name, "predicted": self.predicted, "predicted_std": self.predicted_std,
                "flown": self.flown, "z": self.z}


def predict_held_out(learner: PilcoLearner, rows: np.ndarray, params: Params, init_mean: np.ndarray,
                     flown: float, name: str) -> HeldOutPrediction:
    """Predict an episode's summed cost without its transitions (``rows`` of the learner's dataset).

    ``params``: the policy that flew it; ``init_mean``: its first state (the spread is the config's
    initial covariance, as in training); ``flown``: the cost it really had.

    Raises:
        ConfigError: no fitted model, or ``rows`` leave no transition to condition on.
        NumericalError: the held-out posterior or the prediction failed numerically.
    """
    model = learner.model
    if model is None:
        raise ConfigError("fit_model() must be called before a held-out prediction")
    x, y = learner.dataset.model_data(learner.spec.angle_indices, learner.spec.dynamics_index,
                                          learner.spec.model_outputs)
    keep = np.ones(len(x), bool)
    keep[np.asarray(rows, int)] = False
    if not keep.any():
        raise ConfigError("a held-out episode must leave some transitions to condition on")
    post = model.conditioned_on(x[keep], y[keep])
    arrays = learner.arrays._replace(init_mean=np.asarray(init_mean, float))
    out = predict_trajectory(learner.policy, params, learner.rollout_posterior(post, model.kind), learner.spec, arrays)
    return HeldOutPrediction(name, float(np.sum(out["cost_mean"])),
                             math.sqrt(max(float(np.sum(out["cost_var"])), 0.0)), float(flown))
