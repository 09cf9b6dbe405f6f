"""Policy search on a fitted model: batched screening of restart candidates, a cost-width schedule
off the saturating cost's plateau, L-BFGS-B per stage, and retries after a non-finite return.

The saturating cost is flat far from its target: a policy whose predicted states all stay far
away has an expected return at the cost's ceiling and a gradient of about zero, so L-BFGS-B stops
after a few evaluations wherever it starts. A wider cost (weights / w^2) still has a slope there.
On such a plateau the candidates are ranked, and first optimised, under the widened cost; the true
cost then refines the widest stage's result. Every stage keeps the best point it saw.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hil.pilco.errors import NonFiniteError
from hil.pilco.optimise import PolicyOptResult, evaluate_policy, optimise_policy, screen_returns
from hil.pilco.policy import Params, Policy
from hil.pilco.posterior import GPPosterior
from hil.pilco.propagate import LoopArrays, RolloutSpec, widened, with_cov_jitter

#: Variances added to each predicted state covariance on the retries after a non-finite return,
#: relative to the mean initial-state variance (0 first: the exact rollout).
RETRY_JITTERS = (0.0, 1e-8, 1e-6, 1e-4)


@dataclass(frozen=True)
class SearchSettings:
    """How :func:`search_policy` spends its budget (see :class:`~hil.pilco.config.PilcoConfig`)."""

    maxiter: int = 100
    time_budget: float | None = None
    plateau_cost: float | None = 0.6
    plateau_widths: tuple[float, ...] = (4.0,)


def jitter_scale(arr: LoopArrays) -> float:
    """The mean initial-state variance: the unit of :data:`RETRY_JITTERS`."""
    return float(max(np.mean(np.diag(np.asarray(arr.init_cov))), 1e-12))


def on_plateau(value: float, spec: RolloutSpec, level: float | None) -> bool:
    """Whether a return is at least ``level`` times the largest summed cost (every step at 1)."""
    if level is None or not np.isfinite(value):
        return False
    steps = float(np.sum(spec.discount ** np.arange(spec.horizon)))
    return value >= level * steps


def search_policy(
    policy: Policy,
    start: Params,
    candidates: list[Params],
    post: GPPosterior,
    spec: RolloutSpec,
    arr: LoopArrays,
    settings: SearchSettings,
    *,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    jitter: float = 0.0,
) -> tuple[PolicyOptResult, float]:
    """Screen ``start`` and ``candidates``, optimise the best, and retry with covariance jitter.

    Each attempt uses the next of :data:`RETRY_JITTERS` not below ``jitter`` (the one the caller's
    last rollout needed); the count of attempts after the first is ``retries`` in the result.

    Returns:
        (the result, whose params are the best under the true cost; the relative jitter it needed).

    Raises:
        NonFiniteError: every candidate's return was non-finite at every jitter.
    """
    t0 = time.perf_counter()
    flats = np.stack([policy.flatten(p) for p in (start, *candidates)])
    if bounds is not None:
        flats = np.clip(flats, *bounds)
    scale = jitter_scale(arr)
    last: NonFiniteError | None = None
    retries = 0
    for rel in (j for j in RETRY_JITTERS if j >= jitter):
        arr_j = with_cov_jitter(arr, rel * scale) if rel > 0 else arr
        try:
            res = _search(policy, flats, post, spec, arr_j, settings, bounds, t0)
        except NonFiniteError as exc:
            last, retries = exc, retries + 1
            continue
        res.retries = retries
        return res, rel
    assert last is not None
    raise NonFiniteError(f"policy search failed at every covariance jitter up to {RETRY_JITTERS[-1]:g}: {last}") from last


def _returns(policy: Policy, flats: np.ndarray, post: GPPosterior, spec: RolloutSpec, arr: LoopArrays) -> np.ndarray:
    """Returns of the rows of ``flats`` (+inf where not finite); one start needs no batched call
    (the value-and-gradient program the optimiser compiles anyway serves it)."""
    if len(flats) > 1:
        return screen_returns(policy, flats, post, spec, arr)
    try:
        return np.array([evaluate_policy(policy, policy.unflatten(flats[0]), post, spec, arr)[0]])
    except NonFiniteError:
        return np.array([np.inf])


def _search(
    policy: Policy,
    flats: np.ndarray,
    post: GPPosterior,
    spec: RolloutSpec,
    arr: LoopArrays,
    settings: SearchSettings,
    bounds: tuple[np.ndarray, np.ndarray] | None,
    t0: float,
) -> PolicyOptResult:
    values = _returns(policy, flats, post, spec, arr)
    if not np.isfinite(values).any():
        raise NonFiniteError("the expected return of every candidate is not finite")
    plateau = on_plateau(float(np.min(values)), spec, settings.plateau_cost)
    stages = (*(settings.plateau_widths if plateau else ()), 1.0)
    # on the plateau the true cost cannot rank the candidates: the widest stage's cost does
    ranking = values if stages[0] == 1.0 else _returns(policy, flats, post, spec, widened(arr, stages[0]))
    pick = int(np.argmin(np.where(np.isfinite(values), ranking, np.inf)))
    x = flats[pick]
    evals = rejected = 0
    res: PolicyOptResult | None = None
    for k, width in enumerate(stages):
        budget = None
        if settings.time_budget is not None:
            left = settings.time_budget - (time.perf_counter() - t0)
            budget = max(left / (len(stages) - k), 0.25 * settings.time_budget / len(stages))
        stage_arr = arr if width == 1.0 else widened(arr, width)
        # the stages share the iterations: a search off the plateau costs what a plain one does
        res = optimise_policy(policy, policy.unflatten(x), post, spec, stage_arr,
                              maxiter=max(settings.maxiter // len(stages), 1), time_budget=budget, bounds=bounds)
        x = policy.flatten(res.params)
        evals, rejected = evals + res.n_evals, rejected + res.n_rejected
    assert res is not None
    initial = float(values[0]) if np.isfinite(values[0]) else float(values[pick])
    return PolicyOptResult(res.params, res.value, initial, evals, rejected, time.perf_counter() - t0, res.message,
                           restart=pick, stages=stages)
