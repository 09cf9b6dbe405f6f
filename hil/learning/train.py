"""One training iteration between dives: fit the dynamics GP, optimise the policy, predict its risk.

Plain functions over arrays and files; the campaign and ``hil train`` call :func:`train_policy`.
"""

from __future__ import annotations

import dataclasses
import math
import platform
import time
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from hil.learning.spec import BreachLimit, LearningSpec, training_cost
from hil.pilco.calibration import predict_held_out
from hil.pilco.config import PilcoConfig
from hil.pilco.dataset import Dataset
from hil.pilco.errors import NumericalError
from hil.pilco.gp import GPFitConfig, GPHyperparameters, full_posterior
from hil.pilco.learner import PilcoLearner
from hil.pilco.optimise import compile_seconds
from hil.pilco.posterior import predict_np
from hil.scenario.recipe import Recipe

HELD_OUT_FRACTION = 0.1
HELD_OUT_MAX_SUPPORT = 800
"""The held-out check conditions an exact GP on at most this many of the other transitions."""


def numeric_environment() -> dict[str, str]:
    """The versions a training's numbers depend on, by package."""
    out = {"python": platform.python_version()}
    for name in ("numpy", "scipy", "jax", "jaxlib"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "absent"
    return out


@dataclass
class TrainReport:
    """What a training iteration did and predicts (JSON-able through :meth:`as_dict`)."""

    n_transitions: int
    n_held_out: int
    model_kind: str
    held_out_rmse: dict[str, float]
    held_out_smse: dict[str, float]
    predicted_cost: float
    predicted_cost_std: float
    breach_probability: float
    breach_by_limit: dict[str, float]
    fit_seconds: float
    optimise_seconds: float
    total_seconds: float
    optimiser_message: str
    policy_evals: int = 0
    """Objective evaluations of the (first) policy optimisation; with its message, whether the
    wall-clock cap or the iteration bound stopped it."""
    objective_start: float = math.nan
    objective_end: float = math.nan
    """The optimised objective (expected cost plus limit penalty) before and after that optimisation."""
    penalised: bool = False
    refused: bool = False
    notes: list[str] = field(default_factory=list)
    policy_input_noise_sd: dict[str, float] = field(default_factory=dict)
    """Std of the measurement noise on each state the policy acts on, as given to the rollouts (units of the state)."""
    calibration: list[dict[str, Any]] = field(default_factory=list)
    """Per held-out policy dive: the cost this training's model predicts for it without its
    transitions (``predicted`` +/- ``predicted_std``), the cost it flew and their z-score."""
    compile_seconds: float = 0.0
    """The part of ``optimise_seconds`` spent compiling rollout programs (a process's first training
    of each shape); the time cap does not count it."""
    environment: dict[str, str] = field(default_factory=numeric_environment)
    """Versions of what the numbers depend on (Python, numpy, scipy, jax, jaxlib): a seeded SIL
    campaign repeats exactly only in the same environment."""
    numerics: dict[str, int] = field(default_factory=dict)
    """Numerical trouble the training absorbed, as counts (``PilcoLearner.numerics``, over the first
    and the penalised optimisation): GP fits retried, non-finite evidence and policy trial points
    substituted, rollouts retried with covariance jitter. Non-zero counts are also in ``notes``."""

    def as_dict(self) -> dict[str, Any]:
        """For the report file and the campaign table."""
        return dict(self.__dict__)


MIN_PENALISED_BUDGET_S = 15.0
"""The penalised re-optimisation gets what is left of a capped budget, but at least this, s."""
POLICY_RESTARTS = 0
"""Random policy draws scored against the warm start before each optimisation (``PilcoConfig.policy_restarts``);
off for the shipped recipe (docs/learning.md, "The recipe")."""
NOISE_GAIN_LIMIT = 0.1
"""With the measured policy-input noise: one std of an input's noise may move the linear policy's
pre-squash output at most this much, rad (``PilcoConfig.noise_gain_limit``; about 1.5 deg of fin or
150 rpm per input), so that no gain amplifies sensor noise into the actuators."""
PENALISED_WEIGHT = 20.0
"""Per-step weight of the predicted breach probability in the re-optimisation after a predicted breach."""


@dataclass(frozen=True)
class HeldOutDive:
    """A flown policy dive for the calibration check: its transitions' ``rows`` in the training
    data, the ``params`` of the policy that flew it, its first state and the cost it flew."""

    name: str
    rows: np.ndarray
    params: dict[str, np.ndarray]
    start: np.ndarray
    flown: float


def pilco_config(spec: LearningSpec, init_mean: np.ndarray, init_cov: np.ndarray, recipe: Recipe, *, seed: int,
                 n_centres: int = 10, limits: list[BreachLimit] | None = None, limit_weight: float = 0.0,
                 time_budget_s: float | None = None, obs_noise: np.ndarray | None = None,
                 gp_restarts: int = 1, extra_starts: tuple[tuple[np.ndarray, np.ndarray], ...] = ()) -> PilcoConfig:
    """The PILCO settings for a scenario (sparse above the scenario's limit; limits penalised if weighted;
    ``obs_noise``: (D,) variance of the noise on the state the policy acts on; ``gp_restarts``: 0 when
    the fit starts from the previous hyperparameters, already a good basin; ``extra_starts``: further
    start distributions the policy search averages over, ``PilcoConfig.extra_starts``)."""
    cost = training_cost(spec)
    return PilcoConfig(
        state_dim=spec.state_dim, action_dim=spec.action_dim, horizon=spec.horizon,
        u_max=np.ones(spec.action_dim), init_mean=init_mean, init_cov=init_cov,
        cost_target=cost.target, cost_weights=cost.weights, cost_widths=cost.widths,
        state_limits=tuple((lim.index, lim.low, lim.high) for lim in (limits or [])), limit_weight=limit_weight,
        policy_inputs=spec.policy_inputs, integrators=spec.integrators, policy_bounds=spec.policy_bounds,
        correlated_noise=spec.navigation_error, cost_from=spec.cost_from, dt=spec.dt_s, policy_kind=spec.policy_kind, n_centres=n_centres,
        policy_maxiter=recipe.policy_iterations, seed=seed,
        policy_time_budget=time_budget_s, policy_restarts=POLICY_RESTARTS, linear_bias_limit=spec.bias_limit,
        obs_noise=obs_noise, extra_starts=extra_starts, noise_gain_limit=NOISE_GAIN_LIMIT, policy_squash=spec.policy_squash,
        linear_mask=None if spec.policy_mask is None else np.array(spec.policy_mask, bool),
        linear_signs=None if spec.policy_signs is None else np.array(spec.policy_signs, float),
        revive_saturated=recipe.revive_saturated,
        gp=GPFitConfig(restarts=gp_restarts, sparse_threshold=spec.sparse_limit, n_inducing=min(spec.n_inducing, spec.sparse_limit),
                     seed=seed, standardise=recipe.standardise_model, mean=recipe.model_mean),
    )  # fmt: skip


def initial_distribution(starts: np.ndarray, floor: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of the episodes' first states (N, D), with a variance floor."""
    starts = np.atleast_2d(np.asarray(starts, float))
    mean = starts.mean(axis=0)
    cov = np.cov(starts.T) if len(starts) > 1 else np.zeros((starts.shape[1], starts.shape[1]))
    return mean, np.atleast_2d(cov) + floor * np.eye(starts.shape[1])


def _held_out_split(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng([seed, n])
    mask = np.zeros(n, dtype=bool)
    k = int(n * HELD_OUT_FRACTION) if n >= 50 else 0
    mask[rng.choice(n, size=k, replace=False)] = True
    return mask


def breach_probability(predicted: dict[str, np.ndarray], limits: list[BreachLimit]) -> tuple[float, dict[str, float]]:
    """P(any limit breached over the horizon) from the predicted Gaussian marginals.

    Per limit, the largest per-step probability of leaving [low, high]; overall, the union bound of
    those (capped at 1). Marginals ignore correlation over time, so this is an estimate, logged beside
    what then happens in the dive.
    """
    from scipy.stats import norm

    mean, cov = predicted["state_mean"], predicted["state_cov"]
    per: dict[str, float] = {}
    for lim in limits:
        m = mean[:, lim.index]
        s = np.sqrt(np.maximum(cov[:, lim.index, lim.index], 1e-12))
        p = norm.cdf((lim.low - m) / s) + norm.sf((lim.high - m) / s)
        per[lim.name] = float(np.max(p))
    return min(1.0, float(sum(per.values()))), per


def train_policy(
    spec: LearningSpec,
    data: tuple[np.ndarray, np.ndarray, np.ndarray],
    starts: np.ndarray,
    recipe: Recipe,
    *,
    seed: int,
    previous_params: dict[str, np.ndarray] | None = None,
    previous_hyper: GPHyperparameters | None = None,
    obs_noise: np.ndarray | None = None,
    imitate: tuple[np.ndarray, np.ndarray] | None = None,
    held_out: tuple[HeldOutDive, ...] = (),
    cruise: np.ndarray | None = None,
) -> tuple[PilcoLearner, TrainReport]:
    """Fit the GP on all transitions, optimise the policy (warm start), predict cost and breach risk.

    The GP fit is warm-started from ``previous_hyper`` (the last iteration's hyperparameters) with no
    random restarts; the first fit uses the configured restarts.
    The predicted probability of leaving the spec's breach limits (``recipe.learn_pitch_limit_deg``)
    is part of the optimised cost (``recipe.limit_penalty`` per step). When the predicted breach
    probability still passes ``recipe.breach_threshold`` the policy is optimised once more with the
    weight ``PENALISED_WEIGHT`` (or the limit penalty if larger; ``penalised``); if it is still
    above, ``refused`` is set and the caller must not fly it. ``recipe.policy_seconds`` caps the
    optimisations (0 or None: iterations only). ``obs_noise``: (D,) variance of the measurement noise
    on the policy's inputs, in every rollout (e.g. ``dataset.measurement_noise``).
    ``imitate``: (states, normalised actions) of a demonstration; without ``previous_params`` the
    (linear) policy starts from their least-squares fit instead of a random draw.
    ``recipe.revive_saturated``: before each optimisation, redraw the actions saturated on one side
    along the whole predicted rollout (``PilcoConfig.revive_saturated``).
    ``held_out``: flown policy dives whose cost the fitted model predicts without their transitions
    (``TrainReport.calibration``); one that fails numerically is left out with a note.
    ``cruise``: (N, D) states of a regime past the training horizon (``recipe.cruise_start``): the
    policy search also scores a rollout from their mean and covariance (``PilcoConfig.extra_starts``).

    Raises:
        DatasetError, NumericalError: from the PILCO library (too little data, numerical failure).
    """
    # Single-threaded BLAS: small matrices, and threads spin-waiting on a busy machine cost 100x.
    with threadpool_limits(limits=1, user_api="blas"):
        return _train_policy(spec, data, starts, recipe, seed=seed, previous_params=previous_params,
                             previous_hyper=previous_hyper, obs_noise=obs_noise, imitate=imitate,
                             held_out=held_out, cruise=cruise)


def _train_policy(spec: LearningSpec, data: tuple[np.ndarray, np.ndarray, np.ndarray], starts: np.ndarray,
                  recipe: Recipe, *, seed: int, previous_params: dict[str, np.ndarray] | None,
                  previous_hyper: GPHyperparameters | None, obs_noise: np.ndarray | None,
                  imitate: tuple[np.ndarray, np.ndarray] | None,
                  held_out: tuple[HeldOutDive, ...], cruise: np.ndarray | None) -> tuple[PilcoLearner, TrainReport]:
    t_start = time.perf_counter()
    x, u, x_next = data
    notes: list[str] = []
    mean0, cov0 = initial_distribution(starts)
    extra = (initial_distribution(cruise),) if cruise is not None and len(cruise) > 1 else ()
    if extra:
        notes.append(f"policy scored from the start and from {len(cruise)} cruise states past the horizon")
    budget = recipe.policy_seconds or None
    limits = spec.breach_limits(recipe.learn_pitch_limit_deg)
    breach_threshold, limit_penalty = recipe.breach_threshold, recipe.limit_penalty
    warm = previous_hyper is not None and previous_hyper.lengthscales.shape == (spec.state_dim, spec.state_dim + spec.action_dim)
    learner = PilcoLearner(pilco_config(spec, mean0, cov0, recipe, seed=seed, limits=limits,
                                        limit_weight=limit_penalty, time_budget_s=budget, obs_noise=obs_noise,
                                        gp_restarts=0 if warm else 1, extra_starts=extra))
    full = Dataset(spec.state_dim, spec.action_dim)
    full.add_transitions(x, u, x_next)
    learner.dataset = full
    model = learner.fit_model(previous_hyper if warm else None)
    fit_s = time.perf_counter() - t_start
    # Held-out check: a random 10 % predicted by the GP conditioned on the other 90 % (at most
    # HELD_OUT_MAX_SUPPORT of them). The hyperparameters are those fitted on everything:
    # conditioning, not fitting, is what is held out, so the check is one Cholesky, not a second fit.
    held = _held_out_split(len(x), seed)
    rmse: dict[str, float] = {}
    smse: dict[str, float] = {}
    if held.any():
        outputs = learner.spec.model_outputs
        xin, y = full.model_data(learner.spec.angle_indices, learner.spec.dynamics_inputs, outputs)
        support = np.flatnonzero(~held)
        if len(support) > HELD_OUT_MAX_SUPPORT:  # an exact GP on thousands of points would cost minutes
            support = np.random.default_rng([seed, 1]).choice(support, HELD_OUT_MAX_SUPPORT, replace=False)
        post = full_posterior(model.hyper, xin[support], y[support])
        pred, _ = predict_np(post, xin[held])
        for i, name in enumerate(spec.state_names[k] for k in outputs):
            err = pred[:, i] - y[held, i]
            rmse[name] = float(np.sqrt(np.mean(err**2)))
            smse[name] = float(np.mean(err**2) / max(np.var(y[held, i]), 1e-12))
    else:
        notes.append("fewer than 50 transitions: no held-out check")
    calibration = []
    for dive in held_out:
        try:
            calibration.append(predict_held_out(learner, dive.rows, dive.params, dive.start, dive.flown,
                                                dive.name).as_dict())
        except NumericalError as exc:
            notes.append(f"held-out prediction of {dive.name} failed: {exc}")
    if previous_params is not None:
        learner.params = {k: np.asarray(v, float) for k, v in previous_params.items()}
    elif imitate is not None:
        learner.imitate(*imitate)
        notes.append(f"policy started from a least-squares fit of {len(imitate[0])} demonstrated actions")
    t_opt, compiled_before = time.perf_counter(), compile_seconds()
    res = learner.improve_policy()
    if learner.revived:
        notes.append(f"actions {', '.join(spec.actions.names[f] for f in learner.revived)} were saturated on one "
                     "side along the whole predicted rollout: redrawn before the optimisation")
    predicted = learner.predict()
    p_breach, per = breach_probability(predicted, limits)
    penalised = refused = False
    if p_breach > breach_threshold:
        penalised = True
        weight = max(PENALISED_WEIGHT, limit_penalty)  # never weaker than the first optimisation's
        notes.append(f"predicted breach {p_breach:.3f} > {breach_threshold}: re-optimised with the probability "
                     f"of leaving the limits weighted {weight:g} per step")
        penalised_recipe = dataclasses.replace(recipe, revive_saturated=False)  # the revive ran already
        penalised_learner = PilcoLearner(pilco_config(spec, mean0, cov0, penalised_recipe, seed=seed, limits=limits,
                                                      limit_weight=weight, obs_noise=obs_noise, extra_starts=extra,
                                                      time_budget_s=None if budget is None else
                                                      max(MIN_PENALISED_BUDGET_S, budget - (res.seconds - res.compile_seconds))),
                                                      full)
        penalised_learner.model = model
        penalised_learner.params = learner.params
        penalised_learner.improve_policy()
        # Judge the penalised policy on the original cost, so predicted costs stay comparable.
        learner.params = penalised_learner.params
        predicted = learner.predict()
        p_breach, per = breach_probability(predicted, limits)
        refused = p_breach > breach_threshold
        if refused:
            notes.append(f"still {p_breach:.3f} after the penalty: refused")
    opt_s, compile_s = time.perf_counter() - t_opt, compile_seconds() - compiled_before
    numerics = dict(learner.numerics)
    if penalised:
        for key, count in penalised_learner.numerics.items():
            numerics[key] = numerics.get(key, 0) + count
    if any(numerics.values()):
        notes.append("numerical trouble absorbed: " + ", ".join(f"{k} {v}" for k, v in numerics.items() if v))
    cost_mean = float(np.sum(predicted["cost_mean"]))
    cost_std = float(math.sqrt(max(float(np.sum(predicted["cost_var"])), 0.0)))
    report = TrainReport(
        n_transitions=len(x), n_held_out=int(held.sum()), model_kind=model.kind, held_out_rmse=rmse,
        held_out_smse=smse, predicted_cost=cost_mean, predicted_cost_std=cost_std, breach_probability=p_breach,
        breach_by_limit=per, fit_seconds=fit_s, optimise_seconds=opt_s, total_seconds=time.perf_counter() - t_start,
        optimiser_message=res.message, policy_evals=res.n_evals, objective_start=res.initial_value,
        objective_end=res.value, penalised=penalised, refused=refused, notes=notes,
        policy_input_noise_sd={} if obs_noise is None else
        {n: float(math.sqrt(v)) for n, v in zip(spec.state_names, obs_noise)}, numerics=numerics,
        calibration=calibration, compile_seconds=compile_s,
    )  # fmt: skip
    return learner, report


def save_hyper(path: Path, hyper: GPHyperparameters) -> None:
    """The dynamics GP's hyperparameters, to warm-start the next fit."""
    save_params(path, {"lengthscales": hyper.lengthscales, "signal_var": hyper.signal_var, "noise_var": hyper.noise_var})


def load_hyper(path: Path) -> GPHyperparameters:
    """Read what :func:`save_hyper` wrote."""
    d = load_params(path)
    return GPHyperparameters(d["lengthscales"], d["signal_var"], d["noise_var"])


def save_params(path: Path, params: dict[str, np.ndarray]) -> None:
    """The policy's trainable parameters (to warm-start the next iteration), as npz without pickle."""
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **{k: np.asarray(v, float) for k, v in params.items()})
    tmp.replace(path)


def load_params(path: Path) -> dict[str, np.ndarray]:
    """Read what :func:`save_params` wrote."""
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


