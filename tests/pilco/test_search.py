"""Policy search: the plateau of the saturating cost, batched screening, retries and their counts,
the fixed model capacity and the compilation cache's location."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import hil.pilco.learner as learner_mod
import hil.pilco.search as search_mod
from hil.pilco._jax import CACHE_ENV, compilation_cache_dir
from hil.pilco.errors import ConfigError, NonFiniteError, NotPositiveDefiniteError
from hil.pilco.learner import PilcoLearner
from hil.pilco.optimise import evaluate_policy, screen_returns

from .test_learner import PointMass, _config, _random_dataset


def _far_target(**kw) -> PilcoLearner:  # noqa: ANN003
    """Point mass, target at +1 with a 0.05 wide cost: from rest every policy predicts the ceiling."""
    cfg = replace(_config(policy_restarts=0, **kw), cost_weights=np.diag([400.0, 0.0]))
    learner = PilcoLearner(cfg, dataset=_random_dataset(PointMass(2), 3, 40))
    learner.fit_model()
    learner.params = {"weights": np.zeros((1, 2)), "bias": np.array([-0.3])}  # pushing away from the target
    return learner


def test_a_wider_cost_leads_off_the_plateau_where_the_true_cost_is_flat() -> None:
    flat = _far_target(plateau_cost=None)
    start, _ = flat.expected_return()
    assert start > 0.95 * flat.config.horizon, "the start is on the plateau"
    plain = flat.improve_policy()
    assert plain.stages == (1.0,) and plain.value == pytest.approx(start), "no gradient: nothing gained"
    widened = _far_target(plateau_cost=0.9, plateau_widths=(20.0,))
    res = widened.improve_policy()
    assert res.stages == (20.0, 1.0)
    assert res.value < plain.value - 0.1, (res.value, plain.value)
    assert widened.params["bias"][0] > 0.0, "it now pushes towards the target"
    np.testing.assert_allclose(widened.expected_return()[0], res.value)


def test_on_the_plateau_both_searches_run_and_the_better_under_the_true_cost_wins() -> None:
    """A high cost that still has a slope (the plateau level set below it): the true-cost search
    and the widened one both run; whichever is kept, none is worse than the true-cost search alone."""
    def learner(**kw):  # noqa: ANN003, ANN202
        out = PilcoLearner(_config(policy_restarts=0, **kw), dataset=_random_dataset(PointMass(2), 3, 40))
        out.fit_model()
        return out

    alone = learner(plateau_cost=None).improve_policy()
    both = learner(plateau_cost=0.01, plateau_widths=(20.0,)).improve_policy()
    assert alone.stages == (1.0,)
    assert both.value <= alone.value + 1e-9 and both.n_evals > alone.n_evals


def test_a_true_cost_search_that_leaves_the_plateau_runs_alone() -> None:
    """A start on the plateau whose true-cost search ends below it: the widened search, which would
    double the evaluations, does not run."""
    def learner(**kw):  # noqa: ANN003, ANN202
        out = PilcoLearner(_config(policy_restarts=0, **kw), dataset=_random_dataset(PointMass(2), 3, 40))
        out.fit_model()
        return out

    plain = learner(plateau_cost=None)
    steps = float(np.sum(plain.spec.discount ** np.arange(plain.spec.horizon)))
    alone = plain.improve_policy()
    level = 0.5 * (alone.initial_value + alone.value) / steps  # the start above it, the end below
    assert alone.value < level * steps < alone.initial_value
    res = learner(plateau_cost=level, plateau_widths=(20.0,)).improve_policy()
    assert res.stages == (1.0,) and res.n_evals == alone.n_evals
    assert res.value == pytest.approx(alone.value)


def test_a_limit_penalty_is_not_the_plateau() -> None:
    """A return made high by a limit penalty (a limit every state breaks, weighted 5 per step) over
    a cost with a slope: the search is the one without a plateau rule, since widening the cost
    cannot lower the penalty; a level the cost itself reaches does add the widened searches."""
    def learner(**kw):  # noqa: ANN003, ANN202
        out = PilcoLearner(_config(policy_restarts=0, plateau_widths=(20.0,), **kw),
                           dataset=_random_dataset(PointMass(2), 3, 40))
        out.fit_model()
        return out

    breach = {"state_limits": ((0, 50.0, 60.0),), "limit_weight": 5.0}
    plain = learner(plateau_cost=None, **breach)
    steps = float(np.sum(plain.spec.discount ** np.arange(plain.spec.horizon)))
    start, _ = plain.expected_return()
    alone = plain.improve_policy()
    level = 0.9
    assert start > 5.0 * steps > level * steps, "the penalty alone puts the return above the level"
    res = learner(plateau_cost=level, **breach).improve_policy()
    assert res.stages == (1.0,) and res.n_evals == alone.n_evals and res.value == alone.value
    low = learner(plateau_cost=0.01, **breach).improve_policy()
    assert low.n_evals > alone.n_evals, "a level under the cost itself: the widened searches ran"


def test_the_first_search_on_the_plateau_may_use_the_whole_time_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    """Under a time budget a start on the plateau still gives the true-cost search all of it (one
    the plateau holds stops early by itself); the widened search gets what is left."""
    learner = _far_target(plateau_cost=0.9, plateau_widths=(20.0,), policy_time_budget=30.0)
    shares: list[float] = []
    real_stage = search_mod._stage

    def recording(*a, share, **kw):  # noqa: ANN002, ANN003, ANN202
        shares.append(share)
        return real_stage(*a, share=share, **kw)

    monkeypatch.setattr(search_mod, "_stage", recording)
    res = learner.improve_policy()
    assert res.stages == (20.0, 1.0), "on the plateau: the widened search ran after the first"
    assert shares[0] == 1.0 and len(shares) == 3


@pytest.mark.parametrize("wide_ends_on_plateau", [True, False])
def test_a_widened_search_stuck_on_the_plateau_is_followed_by_one_from_a_fresh_draw(
        monkeypatch: pytest.MonkeyPatch, wide_ends_on_plateau: bool) -> None:
    """The widened search starts from the candidate the wide cost ranks first (here the current
    parameters); only if it ends on the plateau too does a third start, from the best fresh draw
    (not the perturbation of the current parameters that ranks above it)."""
    learner = PilcoLearner(_config(policy_restarts=4), dataset=_random_dataset(PointMass(2), 3, 40))
    learner.fit_model()
    starts: list[np.ndarray] = []
    real_stage = search_mod._stage

    def recording(policy, x, *a, **kw):  # noqa: ANN001, ANN002, ANN003, ANN202
        starts.append(np.array(x))
        return real_stage(policy, x, *a, **kw)

    def ranked(policy, flats, post, spec, arr):  # noqa: ANN001, ANN202
        if float(np.max(arr.cost_weights)) == float(np.max(learner.arrays.cost_weights)):
            return np.full(len(flats), 1e3)  # the true cost: every start on the plateau
        return np.array([1.0, 5.0, 2.0, 4.0, 3.0])  # wide: current, fresh, perturbed, fresh, perturbed

    # on the plateau: the screened start, the true-cost search's end, then the widened search's end
    verdicts = iter([True, True, wide_ends_on_plateau, True])
    monkeypatch.setattr(search_mod, "on_plateau", lambda *a: next(verdicts))
    monkeypatch.setattr(search_mod, "_stage", recording)
    monkeypatch.setattr(search_mod, "_returns", ranked)
    candidates, fresh = learner._candidates()
    assert fresh == (0, 2)
    search_mod.search_policy(learner.policy, learner.params, candidates, learner._posterior(), learner.spec,
                             learner.arrays, search_mod.SearchSettings(maxiter=4, plateau_cost=0.9,
                                                                       plateau_widths=(20.0,)), fresh=fresh)
    flats = [learner.policy.flatten(p) for p in (learner.params, *candidates)]
    np.testing.assert_array_equal(starts[0], flats[0])  # the true-cost search: the first of equals
    np.testing.assert_array_equal(starts[1], flats[0])  # widened: the wide cost's first
    if wide_ends_on_plateau:
        assert len(starts) == 5  # true cost, then two widened searches of two stages each
        np.testing.assert_array_equal(starts[3], flats[3])  # the better fresh draw
    else:
        assert len(starts) == 3


def test_restart_screening_leaves_a_bad_warm_start(monkeypatch: pytest.MonkeyPatch) -> None:
    """The search starts from the best screened candidate: a draw where the warm start pushes the
    wrong way at full force, the warm start where no draw beats it."""
    learner = PilcoLearner(_config(policy_restarts=8, seed=2, plateau_cost=None),
                           dataset=_random_dataset(PointMass(4), 5, 40))
    learner.fit_model()
    starts: list[np.ndarray] = []

    def first_only(policy, x, *a, **kw):  # type: ignore[no-untyped-def]
        starts.append(np.array(x))
        return real_stage(policy, x, *a, **kw)

    real_stage = search_mod._stage
    monkeypatch.setattr(search_mod, "_stage", first_only)

    def searched_from(bias: float) -> tuple[float, float, int]:
        learner.params = {"weights": np.zeros((1, 2)), "bias": np.array([bias])}  # the target is at +1
        warm, _ = learner.expected_return()
        starts.clear()
        res = learner.improve_policy(maxiter=2)
        begun = evaluate_policy(learner.policy, learner.policy.unflatten(starts[0]), learner._posterior(),
                                learner.spec, learner.arrays)[0]
        return warm, begun, res.restart

    stuck, begun, restart = searched_from(-np.pi / 2)
    assert restart > 0 and begun < stuck, "a random draw beat the bad warm start"
    best, begun, restart = searched_from(np.pi / 2)  # the best constant push
    assert begun <= best * (1 + 1e-9), "the warm start is left only for a better draw"


def test_screening_in_one_batch_equals_single_evaluations() -> None:
    learner = PilcoLearner(replace(_config(), policy_kind="rbf", n_centres=4),
                           dataset=_random_dataset(PointMass(1), 2, 30))
    learner.fit_model()
    cands = [learner.params, *learner._candidates()[0]]
    flats = np.stack([learner.policy.flatten(p) for p in cands])
    batch = screen_returns(learner.policy, flats, learner._posterior(), learner.spec, learner.arrays)
    single = [evaluate_policy(learner.policy, p, learner._posterior(), learner.spec, learner.arrays)[0] for p in cands]
    np.testing.assert_allclose(batch, single, rtol=1e-9)
    assert len(set(np.round(batch, 6))) == len(cands), "the candidates differ"


def test_further_starts_make_the_return_the_mean_over_every_start() -> None:
    ds = _random_dataset(PointMass(1), 2, 30)
    far = (np.array([1.5, 0.3]), 0.1**2 * np.eye(2))
    one = PilcoLearner(_config(), dataset=ds)
    both = PilcoLearner(_config(extra_starts=(far,)), dataset=ds)
    at_far = PilcoLearner(replace(_config(), init_mean=far[0], init_cov=far[1]), dataset=ds)
    model = one.fit_model()
    for lr in (both, at_far):
        lr.model, lr.params = model, one.params
    value = {k: evaluate_policy(lr.policy, one.params, lr._posterior(), lr.spec, lr.arrays)[0]
             for k, lr in (("one", one), ("both", both), ("far", at_far))}
    assert value["both"] == pytest.approx(0.5 * (value["one"] + value["far"]), rel=1e-9)
    assert abs(value["far"] - value["one"]) > 0.1, "the two starts cost differently"
    # the prediction (and so the predicted cost and the breach check) stays the first start's
    np.testing.assert_allclose(both.predict()["state_mean"], one.predict()["state_mean"], rtol=1e-9)


def test_a_further_start_has_its_shapes_checked() -> None:
    with pytest.raises(ConfigError, match="extra start 0"):
        PilcoLearner(_config(extra_starts=((np.zeros(3), np.eye(3)),)))
    with pytest.raises(NotPositiveDefiniteError, match="extra start 0"):
        PilcoLearner(_config(extra_starts=((np.zeros(2), -np.eye(2)),)))


def test_a_non_finite_return_is_retried_with_jitter_and_counted(monkeypatch: pytest.MonkeyPatch) -> None:
    real = search_mod._search

    def flaky(policy, flats, post, spec, arr, *a):  # noqa: ANN001, ANN002, ANN202
        if float(arr.cov_jitter) == 0.0:
            raise NonFiniteError("expected return is not finite")
        return real(policy, flats, post, spec, arr, *a)

    monkeypatch.setattr(search_mod, "_search", flaky)
    learner = PilcoLearner(_config(), dataset=_random_dataset(PointMass(2), 3, 30))
    learner.fit_model()
    res = learner.improve_policy()
    assert res.retries == 1 and learner.numerics["rollout_retries"] == 1
    assert np.isfinite(res.value)
    monkeypatch.setattr(search_mod, "_search", lambda *a: (_ for _ in ()).throw(NonFiniteError("always")))
    with pytest.raises(NonFiniteError, match="every covariance jitter"):
        learner.improve_policy()


def test_a_failed_gp_fit_is_retried_from_the_heuristic_start(monkeypatch: pytest.MonkeyPatch) -> None:
    learner = PilcoLearner(_config(), dataset=_random_dataset(PointMass(2), 3, 30))
    learner.fit_model()
    real, calls = learner_mod.fit_gp, []

    def failing_warm(x, y, *, config, init):  # noqa: ANN001, ANN202
        calls.append(init)
        if init is not None:
            raise NotPositiveDefiniteError("GP Gram matrix is not positive definite")
        return real(x, y, config=config, init=init)

    monkeypatch.setattr(learner_mod, "fit_gp", failing_warm)
    model = learner.fit_model()
    assert calls[0] is not None and calls[1] is None, "the warm start first, then the heuristic one"
    assert learner.numerics["gp_fit_retries"] == 1 and learner.model is model


def test_the_model_keeps_one_padded_shape_as_the_data_grow() -> None:
    ds = _random_dataset(PointMass(2), 3, 20)
    learner = PilcoLearner(_config(model_capacity=50), dataset=ds)
    learner.fit_model()
    assert np.shape(learner._posterior().support) == (50, 3)
    ds.add_transitions(*(a[:25] for a in (ds.states, ds.actions, ds.next_states)))
    learner.fit_model()
    assert np.shape(learner._posterior().support) == (50, 3)
    ds.add_transitions(*(a[:20] for a in (ds.states, ds.actions, ds.next_states)))
    learner.fit_model()  # 60 points: beyond the capacity, the next multiple of pad_step
    assert np.shape(learner._posterior().support) == (64, 3)


def test_the_compilation_cache_dir_follows_the_environment(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "c"))
    assert compilation_cache_dir() == tmp_path / "c"
    monkeypatch.setenv(CACHE_ENV, "off")
    assert compilation_cache_dir() is None
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert compilation_cache_dir() == tmp_path / "mullaya-hil" / "jax"
