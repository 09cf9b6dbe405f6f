"""FITC: equal to the full GP when inducing = training inputs, close with fewer, exact moments; Titsias' bound."""

from __future__ import annotations

import numpy as np
import pytest

from hil.pilco._jax import jnp
from hil.pilco.evidence import (
    Curb,
    negative_log_evidence,
    pack_raw,
    vfe_negative_log_evidence,
)
from hil.pilco.gp import GPFitConfig, GPHyperparameters, fit_gp, full_posterior
from hil.pilco.moments import gp_moments_jit
from hil.pilco.posterior import predict_np
from hil.pilco.sparse import fitc_posterior, select_inducing

from .conftest import check_moments_mc, random_spd, toy_data

HYP = GPHyperparameters(np.array([[1.0, 1.4], [0.8, 2.0]]), np.array([1.0, 0.6]), np.array([1e-2, 5e-3]))


def test_fitc_with_all_points_equals_full_gp() -> None:
    rng = np.random.default_rng(20)
    x, y = toy_data(rng, 40, 2, 2)
    full = full_posterior(HYP, x, y)
    fitc = fitc_posterior(HYP.lengthscales, HYP.signal_var, HYP.noise_var, x, y, x)
    xt = rng.standard_normal((50, 2))
    (mf, vf), (ms, vs) = predict_np(full, xt), predict_np(fitc, xt)
    np.testing.assert_allclose(ms, mf, atol=1e-7)
    np.testing.assert_allclose(vs, vf, atol=1e-7)


def test_fitc_close_to_full_gp_on_small_data() -> None:
    rng = np.random.default_rng(21)
    x, y = toy_data(rng, 200, 2, 2)
    full = full_posterior(HYP, x, y)
    z = select_inducing(x, 60, seed=0)
    fitc = fitc_posterior(HYP.lengthscales, HYP.signal_var, HYP.noise_var, x, y, z)
    xt = rng.standard_normal((100, 2)) * 0.8
    (mf, vf), (ms, vs) = predict_np(full, xt), predict_np(fitc, xt)
    # measured: RMS 0.2 %, max 2 % of std(y); max variance gap 0.018 (60 of 200 points)
    assert np.sqrt(np.mean((ms - mf) ** 2)) < 0.01 * np.std(y)
    assert np.max(np.abs(ms - mf)) < 0.05 * np.std(y)
    assert np.max(np.abs(vs - vf)) < 0.05 * HYP.signal_var.max()
    m, s = np.array([0.2, -0.1]), 0.3 * np.eye(2)
    mom_f = gp_moments_jit(full, jnp.asarray(m), jnp.asarray(s))
    mom_s = gp_moments_jit(fitc, jnp.asarray(m), jnp.asarray(s))
    np.testing.assert_allclose(np.asarray(mom_s[0]), np.asarray(mom_f[0]), atol=0.02)
    np.testing.assert_allclose(np.asarray(mom_s[1]), np.asarray(mom_f[1]), atol=0.02)


def test_fitc_moments_match_monte_carlo() -> None:
    rng = np.random.default_rng(22)
    x, y = toy_data(rng, 120, 2, 2)
    fitc = fitc_posterior(HYP.lengthscales, HYP.signal_var, HYP.noise_var, x, y, select_inducing(x, 15, seed=1))
    m, s = np.array([0.1, 0.3]), random_spd(rng, 2, 0.6)
    mean, cov, c = (np.asarray(a) for a in gp_moments_jit(fitc, jnp.asarray(m), jnp.asarray(s)))
    xs = rng.multivariate_normal(m, s, size=200_000)
    mu, var = predict_np(fitc, xs)
    assert np.all(var > 0)
    check_moments_mc(xs, m, mu, mean, cov, c, s, "FITC", extra_var=var)


def test_fit_switches_to_fitc_above_threshold() -> None:
    rng = np.random.default_rng(23)
    x, y = toy_data(rng, 90, 2, 1)
    small = fit_gp(x[:60], y[:60], config=GPFitConfig(restarts=0, sparse_threshold=80, n_inducing=30))
    big = fit_gp(x, y, config=GPFitConfig(restarts=0, sparse_threshold=80, n_inducing=30))
    big_ev = fit_gp(x, y, config=GPFitConfig(restarts=0, sparse_threshold=80, n_inducing=30, sparse_evidence="fitc"))
    assert small.kind == "full" and big.kind == "fitc" and big_ev.kind == "fitc"
    assert big.posterior.support.shape == (30, 2)
    xt = rng.standard_normal((30, 2))
    for model in (big, big_ev):
        assert np.sqrt(np.mean((model.predict(xt)[0] - small.predict(xt)[0]) ** 2)) < 0.1


def test_sparse_evidence_learns_the_noise_a_subset_misses() -> None:
    # Most points in one dense regime (a vehicle's hold), a few spread wide (its transients). On the
    # FITC evidence or Titsias' bound of every point the noise learned is the data's on each draw; on the full
    # evidence of a random n_inducing of them (the default, "subset") it is left to the draw.
    def f(x: np.ndarray) -> np.ndarray:
        return np.sin(2 * x[:, :1]) + 0.3 * x[:, 1:2]

    noise: dict[str, list[float]] = {"fitc": [], "vfe": [], "subset": []}
    for seed in range(6):
        rng = np.random.default_rng(seed)
        x = np.vstack([rng.normal(0.0, 0.15, (900, 2)), rng.uniform(-3, 3, (100, 2))])
        y = f(x) + 0.05 * rng.standard_normal((len(x), 1))
        for evidence, found in noise.items():
            model = fit_gp(x, y, config=GPFitConfig(restarts=0, sparse_threshold=200, n_inducing=30, seed=seed,
                                                    sparse_evidence=evidence))
            assert model.kind == "fitc"
            found.append(float(model.hyper.noise_var[0]))
    assert np.allclose(noise["fitc"], 0.05**2, rtol=0.15), noise
    assert np.allclose(noise["vfe"], 0.05**2, rtol=0.15), noise
    assert not np.allclose(noise["subset"], 0.05**2, rtol=0.15), noise


def test_vfe_is_a_bound_on_the_evidence_exact_with_every_point() -> None:
    # Titsias' bound: with every training input inducing it is the full GP's evidence; with fewer it
    # is never above it, and the gap shrinks as inducing inputs are added.
    rng = np.random.default_rng(25)
    x, y = toy_data(rng, 150, 2, 1)
    curb, std = Curb(), jnp.asarray(x.std(0))
    xa, ya = jnp.asarray(x), jnp.asarray(y[:, 0])
    for ls, sf2, sn2 in ((np.array([1.0, 1.4]), 1.0, 1e-2), (np.array([0.3, 0.5]), 0.5, 1e-3)):
        raw = jnp.asarray(pack_raw(ls, sf2, sn2, curb))
        exact = float(negative_log_evidence(raw, xa, ya, jnp.ones(len(x)), std, curb))
        assert float(vfe_negative_log_evidence(raw, xa, ya, xa, std, curb)) == pytest.approx(exact, abs=1e-5)
        gaps = [float(vfe_negative_log_evidence(raw, xa, ya, jnp.asarray(select_inducing(x, m, seed=0)), std, curb))
                - exact for m in (10, 40, 120)]
        assert all(g > 0 for g in gaps) and gaps[0] > gaps[1] > gaps[2], gaps


def test_select_inducing_spreads_points() -> None:
    rng = np.random.default_rng(24)
    x = np.vstack([rng.normal(0, 0.1, (500, 2)), rng.normal(5, 0.1, (20, 2))])  # small far cluster
    z = select_inducing(x, 10, seed=0)
    assert z.shape == (10, 2) and np.any(z[:, 0] > 4)  # the far cluster is covered
    assert len({tuple(r) for r in z}) == 10
