"""Generic PILCO: GP dynamics models, moment matching, policy search, and a numpy policy file.

Names are imported lazily, so ``import hil.pilco.policy_file`` (the control loop's entry) does not
pull in JAX. Everything else uses JAX in float64 (switched on in :mod:`hil.pilco._jax`).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "PilcoError": "errors",
    "ConfigError": "errors",
    "DatasetError": "errors",
    "NumericalError": "errors",
    "NotPositiveDefiniteError": "errors",
    "NonFiniteError": "errors",
    "PolicyFileError": "errors",
    "PolicyFileFormatError": "errors",
    "PolicyFileVersionError": "errors",
    "PolicyFileHashError": "errors",
    "NumpyPolicy": "policy_file",
    "load_policy": "policy_file",
    "save_policy": "policy_file",
    "augment": "policy_file",
    "Dataset": "dataset",
    "GPFitConfig": "gp",
    "GPHyperparameters": "gp",
    "GPModel": "gp",
    "fit_gp": "gp",
    "full_posterior": "gp",
    "Curb": "evidence",
    "negative_log_evidence": "evidence",
    "negative_log_evidence_np": "evidence",
    "fitc_negative_log_evidence": "evidence",
    "vfe_negative_log_evidence": "evidence",
    "GPPosterior": "posterior",
    "fitc_posterior": "sparse",
    "select_inducing": "sparse",
    "gp_moments": "moments",
    "squash_moments": "moments",
    "trig_moments": "moments",
    "augment_moments": "moments",
    "RBFPolicy": "policy",
    "LinearPolicy": "policy",
    "action_moments": "policy",
    "SaturatingCost": "cost",
    "saturating_cost_moments": "cost",
    "RolloutSpec": "propagate",
    "LoopArrays": "propagate",
    "optimise_policy": "optimise",
    "screen_returns": "optimise",
    "search_policy": "search",
    "SearchSettings": "search",
    "evaluate_policy": "optimise",
    "predict_trajectory": "optimise",
    "loop_arrays": "optimise",
    "PolicyOptResult": "optimise",
    "PilcoConfig": "config",
    "PilcoLearner": "learner",
    "Environment": "records",
    "run_pilco": "trials",
    "TrialRecord": "records",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"hil.pilco.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'hil.pilco' has no attribute {name!r}")
