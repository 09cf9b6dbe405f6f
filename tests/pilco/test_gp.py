"""GP fitting: hyperparameter recovery, noise floor, curbs, restarts keeping the best, gradients."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import hil.pilco.gp as gpmod
from hil.pilco._jax import jax, jnp
from hil.pilco.errors import ConfigError
from hil.pilco.evidence import (
    Curb,
    curb_penalty,
    fitc_negative_log_evidence,
    negative_log_evidence,
    negative_log_evidence_np,
    pack_raw,
)
from hil.pilco.gp import GPFitConfig, fit_gp
from hil.pilco.kernels import se_ard


def _sample_gp(
    rng: np.random.Generator, n: int, ls: np.ndarray, sf2: float, sn2: float
) -> tuple[np.ndarray, np.ndarray]:
    x = rng.uniform(-3.0, 3.0, size=(n, ls.size))
    k = np.asarray(se_ard(x, x, ls, sf2, xp=np)) + 1e-10 * np.eye(n)
    f = np.linalg.cholesky(k) @ rng.standard_normal(n)
    return x, (f + np.sqrt(sn2) * rng.standard_normal(n))[:, None]


def test_hyperparameters_recovered_on_synthetic_data() -> None:
    rng = np.random.default_rng(3)
    ls, sf2, sn2 = np.array([0.7, 2.0]), 1.5, 0.01
    x, y = _sample_gp(rng, 200, ls, sf2, sn2)
    model = fit_gp(x, y, config=GPFitConfig(restarts=0))
    h = model.hyper
    # with 200 points the evidence pins lengthscales to ~10 %, sf2 and sn2 to ~30 % (sampling spread)
    np.testing.assert_allclose(h.lengthscales[0], ls, rtol=0.25)
    np.testing.assert_allclose(h.signal_var[0], sf2, rtol=0.6)
    np.testing.assert_allclose(h.noise_var[0], sn2, rtol=0.35)
    assert model.kind == "full"


def test_noise_floor_holds_on_noiseless_data() -> None:
    rng = np.random.default_rng(4)
    x = rng.uniform(-2, 2, size=(40, 1))
    y = np.sin(2 * x)  # noiseless: the evidence alone would push sn2 towards 0
    model = fit_gp(x, y, config=GPFitConfig(restarts=0, curb=Curb(noise_floor=1e-4)))
    assert model.hyper.noise_var[0] >= 1e-4
    unit = fit_gp(x, y, config=GPFitConfig(restarts=0, curb=Curb(noise_floor=1e-4), standardise=True))
    assert model.hyper.noise_var[0] > unit.hyper.noise_var[0] >= 1e-4 * y.var() * (1 - 1e-9)  # relative to var(y)


def test_a_small_scale_output_is_fitted_like_the_same_output_at_unit_scale() -> None:
    # 5 Hz state increments have variances near 1e-4: an absolute floor there would call most of
    # the signal noise. Standardised, the fit is the same at any scale of the targets.
    rng = np.random.default_rng(5)
    x = rng.uniform(-2, 2, size=(80, 2))
    f = np.sin(2 * x[:, :1]) * np.cos(x[:, 1:])
    y = f + 0.05 * rng.standard_normal(f.shape)
    unit = fit_gp(x, y, config=GPFitConfig(restarts=0, standardise=True)).hyper
    small = fit_gp(x, 0.01 * y, config=GPFitConfig(restarts=0, standardise=True)).hyper
    np.testing.assert_allclose(small.lengthscales, unit.lengthscales, rtol=1e-3)
    np.testing.assert_allclose(small.noise_var, 1e-4 * unit.noise_var, rtol=1e-3)
    assert 1e-4 * 0.05**2 * 0.5 < small.noise_var[0] < 1e-4 * 0.05**2 * 2, "the true noise, not a floor"
    pinned = fit_gp(x, 0.01 * y, config=GPFitConfig(restarts=0)).hyper
    assert pinned.noise_var[0] >= 1e-4 > 10 * small.noise_var[0], "the absolute floor swamps this output"


def test_curb_penalty_is_small_inside_and_steep_outside() -> None:
    curb = Curb()
    std = jnp.ones(2)
    inside = float(curb_penalty(jnp.array([1.0, 3.0]), 1.0, 1e-2, std, curb))
    at_curb = float(curb_penalty(jnp.array([100.0, 1.0]), 1.0, 1e-2, std, curb))
    outside = float(curb_penalty(jnp.array([1000.0, 1.0]), 1.0, 1e-2, std, curb))
    snr_out = float(curb_penalty(jnp.array([1.0, 1.0]), 1.0, 1e-8, std, curb))  # snr 1e4
    assert inside < 1e-10 and at_curb == pytest.approx(1.0, rel=1e-6) and outside > 1e5 and snr_out > 1e3


def test_irrelevant_input_lengthscale_is_curbed() -> None:
    rng = np.random.default_rng(5)
    x = rng.standard_normal((60, 2))
    y = np.sin(x[:, :1]) + 0.01 * rng.standard_normal((60, 1))  # input 2 is irrelevant
    model = fit_gp(x, y, config=GPFitConfig(restarts=0))
    assert model.hyper.lengthscales[0, 1] < 200 * x[:, 1].std()


def test_restarts_keep_the_best_not_the_last(monkeypatch: pytest.MonkeyPatch) -> None:
    """Restart results are faked so that the best is in the middle; fit_gp must take that one."""
    calls: list[np.ndarray] = []
    values = iter([5.0, -7.0, 3.0])

    def fake_minimise(vg, raw0, maxiter):  # noqa: ANN001
        calls.append(raw0)
        return raw0, next(values), 0

    monkeypatch.setattr(gpmod, "_minimise", fake_minimise)
    rng = np.random.default_rng(6)
    x, y = rng.standard_normal((10, 2)), rng.standard_normal((10, 1))
    model = fit_gp(x, y, config=GPFitConfig(restarts=2))
    assert model.restart_values == [[5.0, -7.0, 3.0]]
    best_raw = calls[1]
    expect = pack_raw(model.hyper.lengthscales[0], model.hyper.signal_var[0], model.hyper.noise_var[0], Curb())
    np.testing.assert_allclose(expect, best_raw, rtol=1e-10)


def test_restarts_escape_a_bad_start() -> None:
    rng = np.random.default_rng(7)
    x = rng.uniform(-3, 3, size=(50, 1))
    y = np.sin(2 * x) + 0.05 * rng.standard_normal((50, 1))
    bad = gpmod.GPHyperparameters(np.array([[30.0]]), np.array([0.5]), np.array([0.4]))  # "all noise" basin
    single = fit_gp(x, y, config=GPFitConfig(restarts=0), init=bad)
    multi = fit_gp(x, y, config=GPFitConfig(restarts=3, seed=1), init=bad)
    best = min(multi.restart_values[0])
    assert best <= single.restart_values[0][0]
    # the kept model really is the best restart: its objective equals the minimum
    raw = pack_raw(multi.hyper.lengthscales[0], multi.hyper.signal_var[0], multi.hyper.noise_var[0], Curb())
    val = float(
        negative_log_evidence(
            jnp.asarray(raw), jnp.asarray(x), jnp.asarray(y[:, 0]), jnp.ones(50), jnp.asarray(x.std(0)), Curb()
        )
    )
    assert val == pytest.approx(best, abs=1e-6)


@pytest.mark.parametrize("objective", ["full", "fitc"])
def test_evidence_gradient_matches_finite_differences(objective: str) -> None:
    rng = np.random.default_rng(8)
    x, y = rng.standard_normal((25, 3)), rng.standard_normal(25)
    raw = np.log(np.array([0.8, 1.3, 2.0, 0.9, 0.05]))
    std = jnp.asarray(x.std(0))
    if objective == "full":
        fun = lambda r: negative_log_evidence(r, jnp.asarray(x), jnp.asarray(y), jnp.ones(25), std, Curb())  # noqa: E731
    else:
        z = jnp.asarray(x[:8])
        fun = lambda r: fitc_negative_log_evidence(r, jnp.asarray(x), jnp.asarray(y), z, std, Curb())  # noqa: E731
    fun = jax.jit(fun)
    g = np.asarray(jax.jit(jax.grad(fun))(jnp.asarray(raw)))
    eps = 1e-6
    fd = np.array(
        [
            (float(fun(jnp.asarray(raw + eps * e))) - float(fun(jnp.asarray(raw - eps * e)))) / (2 * eps)
            for e in np.eye(raw.size)
        ]
    )
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-7)


def test_padded_evidence_equals_closed_form() -> None:
    """The jitted, padded objective equals a plain numpy NLML, whatever the padded rows hold."""
    rng = np.random.default_rng(9)
    x, y = rng.standard_normal((20, 2)), rng.standard_normal(20)
    ls, sf2, sn2 = np.array([1.0, 0.7]), 1.2, 0.1
    curb = Curb()
    k = np.asarray(se_ard(x, x, ls, sf2, xp=np)) + sn2 * np.eye(20)
    expect = 0.5 * y @ np.linalg.solve(k, y) + 0.5 * np.linalg.slogdet(k)[1] + 10 * np.log(2 * np.pi)
    raw = jnp.asarray(pack_raw(ls, sf2, sn2, curb))
    std = jnp.asarray(x.std(0))
    mask = jnp.asarray(np.r_[np.ones(20), np.zeros(12)])
    fun = jax.jit(negative_log_evidence, static_argnames=("curb",))
    penalty = float(curb_penalty(jnp.asarray(ls), sf2, sn2, std, curb))
    for fill in (0.0, 1.0):  # zeros or random junk in the 12 padded rows
        xp = np.vstack([x, fill * rng.standard_normal((12, 2))])
        yp = np.r_[y, fill * rng.standard_normal(12)]
        got = fun(raw, jnp.asarray(xp), jnp.asarray(yp), mask, std, curb=curb)
        assert float(got) - penalty == pytest.approx(expect, rel=1e-9)


@pytest.mark.parametrize("curb", [Curb(), Curb(lengthscale=1.5, snr=2.0)])  # second: penalty active
def test_host_evidence_gradient_equals_jax(curb: Curb) -> None:
    """The LAPACK evidence used by fit_gp matches the JAX objective in value and gradient."""
    rng = np.random.default_rng(10)
    x, y = rng.standard_normal((30, 3)), rng.standard_normal(30)
    raw = np.log(np.array([0.8, 1.3, 2.0, 0.9, 0.05]))
    v, g = negative_log_evidence_np(raw, x, y, x.std(0), curb)
    vg = jax.jit(jax.value_and_grad(negative_log_evidence), static_argnames=("curb",))
    vj, gj = vg(jnp.asarray(raw), jnp.asarray(x), jnp.asarray(y), jnp.ones(30), jnp.asarray(x.std(0)), curb=curb)
    assert v == pytest.approx(float(vj), rel=1e-10)
    np.testing.assert_allclose(g, np.asarray(gj), rtol=1e-6)


@pytest.mark.parametrize("log_l", [-800.0, -700.0, 800.0])  # underflow to 0, a divide overflow, exp overflow
def test_host_evidence_calls_an_extreme_line_search_point_infeasible(log_l: float) -> None:
    rng = np.random.default_rng(11)
    x, y = rng.standard_normal((20, 2)), rng.standard_normal(20)
    raw = np.log(np.array([1.0, 1.0, 1.0, 0.1]))
    raw[0] = log_l
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        v, g = negative_log_evidence_np(raw, x, y, x.std(0), Curb())
    assert v == float("inf") and np.all(g == 0.0)
    ok, _ = negative_log_evidence_np(np.log(np.array([1.0, 1.0, 1.0, 0.1])), x, y, x.std(0), Curb())
    assert np.isfinite(ok)


def test_fit_rejects_bad_shapes() -> None:
    with pytest.raises(ConfigError):
        fit_gp(np.zeros((5, 2)), np.zeros((4, 1)))


def _small_trend(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A 10 Hz-like increment: slope 0.01 in u over u in [-0.3, 0.3], noise sd 0.002; its whole
    variance (~4e-5) is below the absolute noise floor (1e-4)."""
    x = np.c_[rng.uniform(-1.0, 1.0, n), rng.uniform(-0.3, 0.3, n)]
    return x, (0.01 * x[:, 1] + 0.002 * rng.standard_normal(n))[:, None]


@pytest.mark.parametrize("threshold", [1000, 100])  # the full GP, then FITC on 60 inducing inputs
def test_a_linear_mean_carries_a_trend_below_the_noise_floor_beyond_the_data(threshold: int) -> None:
    rng = np.random.default_rng(8)
    x, y = _small_trend(rng, 300)
    far = np.array([[0.0, -1.5], [0.0, 1.5]])  # five times the data's reach in u
    cfg = GPFitConfig(restarts=0, sparse_threshold=threshold, n_inducing=60)
    zero, linear = fit_gp(x, y, config=cfg), fit_gp(x, y, config=replace(cfg, mean="linear"))
    assert zero.kind == linear.kind == ("full" if threshold > 300 else "fitc")
    # zero mean: the floor leaves the slope without signal, and beyond the data "no change"
    assert abs(np.diff(zero.predict(far)[0][:, 0])[0]) < 0.005
    np.testing.assert_allclose(np.diff(linear.predict(far)[0][:, 0])[0], 0.03, rtol=0.1)
    np.testing.assert_allclose(linear.hyper.mean_weights[0], [0.0, 0.01], atol=1e-3)
    # conditioning on other data keeps the prior mean: the held-out checks predict with it
    again = linear.conditioned_on(x[:200], y[:200])
    np.testing.assert_allclose(again.mean_weights, linear.posterior.mean_weights)


def test_fit_rejects_an_unknown_mean() -> None:
    x, y = _small_trend(np.random.default_rng(0), 20)
    with pytest.raises(ConfigError, match="mean"):
        fit_gp(x, y, config=GPFitConfig(mean="quadratic"))
