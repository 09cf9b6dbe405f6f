"""Policy search on a fitted model: batched screening of restart candidates, a cost-width schedule
off the saturating cost's plateau, L-BFGS-B per stage, and retries after a non-finite return.

The saturating cost is flat far from its target: a policy whose predicted states all stay far
away has an expected return at the cost's ceiling and a gradient of about zero, so L-BFGS-B stops
after a few evaluations wherever it starts. A wider cost (weights / w^2) still has a slope there.
On such a plateau (the expected cost's: a limit penalty is left out, since widening the cost
cannot lower it) the search under the true cost runs first, from the candidate it ranks first;
if it ends on the plateau too, a second search runs through the widened costs (the true cost last)
from the candidate the widest cost ranks first, and if that ends there as well, a third from the
best fresh draw; the best under the true cost is kept. The widened cost leads off a flat start,
but where the true cost still has a slope it trades the true objective for another. The third
search starts from a fresh draw, not from the current parameters or a perturbation of them: a
search stuck in their basin (a partial swing, for the cart-pole) ends there from any of them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hil.pilco.errors import NonFiniteError
from hil.pilco.optimise import (
    BudgetClock,
    PolicyOptResult,
    evaluate_policy,
    optimise_policy,
    screen_returns,
)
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


def on_plateau(value: float, spec: RolloutSpec, level: float | None, extra_starts: int = 0) -> bool:
    """Whether a return is at least ``level`` times the largest summed cost (every counted step at
    1), the return the mean over the first start and ``extra_starts`` more."""
    if level is None or not np.isfinite(value):
        return False
    steps = (np.sum(spec.cost_steps(True)) + extra_starts * np.sum(spec.cost_steps(False))) / (1 + extra_starts)
    return value >= level * float(steps)


def _cost_part(policy: Policy, flat: np.ndarray, value: float, post: GPPosterior, spec: RolloutSpec,
               arr: LoopArrays) -> float:
    """The expected cost in a return, the limit penalty left out: the plateau is the saturating
    cost's, and widening that cost cannot lower a penalty (one more evaluation when one is set)."""
    if float(arr.limit_weight) == 0.0 or not np.isfinite(value):
        return value
    try:
        return evaluate_policy(policy, policy.unflatten(flat), post, spec, arr._replace(limit_weight=arr.limit_weight * 0.0))[0]
    except NonFiniteError:
        return value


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
    fresh: tuple[int, ...] = (),
) -> tuple[PolicyOptResult, float]:
    """Screen ``start`` and ``candidates``, optimise the best, and retry with covariance jitter.

    ``fresh``: the indices into ``candidates`` of fresh draws (not perturbations of ``start``): where
    the last widened search on the plateau starts.

    Each attempt uses the next of :data:`RETRY_JITTERS` not below ``jitter`` (the one the caller's
    last rollout needed); the count of attempts after the first is ``retries`` in the result.

    Returns:
        (the result, whose params are the best under the true cost; the relative jitter it needed).

    Raises:
        NonFiniteError: every candidate's return was non-finite at every jitter.
    """
    clock = BudgetClock()
    flats = np.stack([policy.flatten(p) for p in (start, *candidates)])
    if bounds is not None:
        flats = np.clip(flats, *bounds)
    scale = jitter_scale(arr)
    last: NonFiniteError | None = None
    retries = 0
    for rel in (j for j in RETRY_JITTERS if j >= jitter):
        arr_j = with_cov_jitter(arr, rel * scale) if rel > 0 else arr
        try:
            res = _search(policy, flats, post, spec, arr_j, settings, bounds, clock, fresh)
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
    clock: BudgetClock,
    fresh: tuple[int, ...] = (),
) -> PolicyOptResult:
    values = _returns(policy, flats, post, spec, arr)
    finite = np.isfinite(values)
    if not finite.any():
        raise NonFiniteError("the expected return of every candidate is not finite")
    pick = int(np.argmin(np.where(finite, values, np.inf)))

    extra = 0 if arr.extra_means is None else int(arr.extra_means.shape[0])

    def stuck(value: float, flat: np.ndarray) -> bool:
        return on_plateau(_cost_part(policy, flat, value, post, spec, arr), spec, settings.plateau_cost, extra)

    plateau = bool(settings.plateau_widths) and settings.plateau_cost is not None and stuck(float(values[pick]), flats[pick])
    # The first search may use all of a time budget: one the plateau holds stops early by itself
    # (no gradient), one that moves leaves the plateau, and the widened searches, which run only
    # after the first, get what is left (at least a quarter each, ``_stage``).
    res = _stage(policy, flats[pick], post, spec, arr, settings, bounds, clock, settings.maxiter, share=1.0)
    evals, rejected, stages, start = res.n_evals, res.n_rejected, (1.0,), pick
    if plateau and stuck(res.value, policy.flatten(res.params)):
        # The true cost found no way off the plateau: a search through the wider costs, the true
        # cost last, from the candidate the widest cost ranks first; if that too ends on the
        # plateau, one more from the best fresh draw. The best end under the true cost is kept.
        # Widening leads off a flat start (the narrow-start pendulum), but trades the true
        # objective for another where the true cost still has a slope (the cart-pole's swing), so
        # it runs only where the true cost could not move. The fresh start is for a search stuck
        # in the basin of the current parameters (the cart-pole's partial swing), where every
        # search from them or their perturbations ends in the same place.
        ranking = _returns(policy, flats, post, spec, widened(arr, settings.plateau_widths[0]))
        usable = finite & np.isfinite(ranking)
        order = [int(i) for i in np.argsort(np.where(usable, ranking, np.inf)) if usable[i]] or [pick]
        fresh_rows = {1 + i for i in fresh}  # flats[0] is the start
        begins = [order[0], *[i for i in order[1:] if i in fresh_rows][:1]]
        wide_stages = (*settings.plateau_widths, 1.0)
        for n, begin in enumerate(begins):
            wide = _widened_search(policy, flats[begin], post, spec, arr, settings, bounds, clock, wide_stages,
                                   portion=1.0 / (len(begins) - n))
            evals, rejected = evals + wide.n_evals, rejected + wide.n_rejected
            if wide.value < res.value:
                res, stages, start = wide, wide_stages, begin
            if not stuck(wide.value, policy.flatten(wide.params)):
                break
    initial = float(values[0]) if np.isfinite(values[0]) else float(values[pick])
    return PolicyOptResult(res.params, res.value, initial, evals, rejected, clock.wall(), res.message,
                           restart=start, stages=stages, compile_seconds=clock.compiling())


def _widened_search(policy: Policy, x: np.ndarray, post: GPPosterior, spec: RolloutSpec, arr: LoopArrays,
                    settings: SearchSettings, bounds: tuple[np.ndarray, np.ndarray] | None, clock: BudgetClock,
                    widths: tuple[float, ...], *, portion: float) -> PolicyOptResult:
    """L-BFGS-B from ``x`` through the costs widened by each of ``widths`` in turn (1.0: the true
    cost), the stages sharing ``settings.maxiter`` and ``portion`` of what is left of the time
    budget; the result's counts are summed over the stages."""
    res, evals, rejected = None, 0, 0
    for k, width in enumerate(widths):
        stage_arr = arr if width == 1.0 else widened(arr, width)
        res = _stage(policy, x, post, spec, stage_arr, settings, bounds, clock, max(settings.maxiter // len(widths), 1),
                     share=portion / (len(widths) - k))
        x = policy.flatten(res.params)
        evals, rejected = evals + res.n_evals, rejected + res.n_rejected
    assert res is not None
    res.n_evals, res.n_rejected = evals, rejected
    return res


def _stage(policy: Policy, x: np.ndarray, post: GPPosterior, spec: RolloutSpec, arr: LoopArrays,
           settings: SearchSettings, bounds: tuple[np.ndarray, np.ndarray] | None, clock: BudgetClock, maxiter: int,
           *, share: float) -> PolicyOptResult:
    """One L-BFGS-B run from ``x``, with ``share`` of what is left of the time budget."""
    budget = None
    if settings.time_budget is not None:
        left = settings.time_budget - clock.elapsed()
        budget = max(left * share, 0.25 * settings.time_budget * share)
    return optimise_policy(policy, policy.unflatten(x), post, spec, arr, maxiter=maxiter, time_budget=budget,
                           bounds=bounds)
