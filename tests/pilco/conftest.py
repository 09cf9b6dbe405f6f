"""Shared helpers of the PILCO tests: Monte Carlo comparisons with standard-error tolerances."""

from __future__ import annotations

import numpy as np
import pytest

from hil.pilco.gp import GPHyperparameters, full_posterior
from hil.pilco.policy_file import augment
from hil.pilco.posterior import GPPosterior

#: Allowed deviation in Monte Carlo standard errors. With fixed seeds the tests are deterministic;
#: 5 SE would be exceeded by chance with probability ~6e-7 per entry if the analytic value is exact.
Z_TOL = 5.0


def mc_close(per_sample: np.ndarray, expected: np.ndarray, what: str, *, z: float = Z_TOL, atol: float = 1e-10) -> None:
    """Assert sample means of per-sample values (N, ...) equal ``expected`` within z standard errors."""
    n = per_sample.shape[0]
    mean = per_sample.mean(0)
    se = per_sample.std(0) / np.sqrt(n)
    err = np.abs(mean - expected)
    bad = err > z * se + atol
    assert not np.any(bad), f"{what}: MC {mean[bad]} vs analytic {np.asarray(expected)[bad]} (SE {se[bad]})"


def check_moments_mc(
    x: np.ndarray,
    m: np.ndarray,
    f: np.ndarray,
    mean: np.ndarray,
    cov: np.ndarray,
    c: np.ndarray,
    s: np.ndarray,
    what: str,
    extra_var: np.ndarray | None = None,
) -> None:
    """Compare analytic (mean (E,), cov (E, E), C (D, E)) with samples x (N, D) -> f (N, E).

    ``extra_var`` (N, E) adds a per-sample latent variance to the diagonal (GP predictive variance).
    The input-output covariance checked is ``S C``.
    """
    mc_close(f, mean, f"{what} mean")
    df = f - mean
    prod = df[:, :, None] * df[:, None, :]
    if extra_var is not None:
        idx = np.arange(f.shape[1])
        prod[:, idx, idx] += extra_var
    mc_close(prod, cov, f"{what} covariance")
    dx = x - m
    mc_close(dx[:, :, None] * df[:, None, :], s @ c, f"{what} input-output covariance")


def assert_return_gradient(policy, params, post, spec, arr, *, directions: int = 1, seed: int = 33) -> None:  # type: ignore[no-untyped-def]
    """The rollout's return gradient equals central differences along random directions (which
    together cover every parameter), and the return is finite."""
    from hil.pilco.optimise import evaluate_policy

    v, g = evaluate_policy(policy, params, post, spec, arr, with_grad=True)
    assert np.isfinite(v)
    flat = policy.flatten(params)
    rng = np.random.default_rng(seed)
    eps = 1e-6
    for _ in range(directions):
        d = rng.standard_normal(flat.size)
        vp, _ = evaluate_policy(policy, policy.unflatten(flat + eps * d), post, spec, arr)
        vm, _ = evaluate_policy(policy, policy.unflatten(flat - eps * d), post, spec, arr)
        assert g @ d == pytest.approx((vp - vm) / (2 * eps), rel=1e-6, abs=1e-8)


def random_spd(rng: np.random.Generator, d: int, scale: float) -> np.ndarray:
    """A random SPD matrix with eigenvalues around scale^2."""
    a = rng.standard_normal((d, d)) * scale
    return a @ a.T / d + 0.3 * scale**2 * np.eye(d)


def toy_data(rng: np.random.Generator, n: int, d: int, e: int, noise: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Smooth nonlinear targets (n, e) at Gaussian inputs (n, d)."""
    x = rng.standard_normal((n, d))
    w = rng.standard_normal((d, e))
    y = np.sin(x @ w) + 0.3 * np.cos(x[:, :1] * 2.0) + noise * rng.standard_normal((n, e))
    return x, y


@pytest.fixture(scope="session")
def toy_posterior() -> GPPosterior:
    """A full posterior, 30 points, D = 3, E = 2, fixed hyperparameters (no fitting cost)."""
    rng = np.random.default_rng(11)
    x, y = toy_data(rng, 30, 3, 2)
    hyp = GPHyperparameters(np.array([[1.0, 1.5, 0.8], [0.7, 2.0, 1.2]]), np.array([0.8, 1.3]), np.array([1e-3, 2e-3]))
    return full_posterior(hyp, x, y)


def angle_loop_model() -> GPPosterior:
    """A GP of a 2-state system whose second state is an angle, one action: inputs [x0, sin x1,
    cos x1, u], outputs the change of both states (the closed-loop tests' model)."""
    rng = np.random.default_rng(30)
    x = rng.standard_normal((25, 2))
    u = rng.uniform(-1.5, 1.5, (25, 1))
    inputs = np.hstack([augment(x, (1,))[:, [0, 2, 3]], u])
    dx = np.c_[0.1 * x[:, 0] + 0.2 * u[:, 0], 0.3 * np.sin(x[:, 1]) - 0.1 * u[:, 0]]
    hyp = GPHyperparameters(np.full((2, 4), 1.5), np.array([0.1, 0.1]), np.array([1e-4, 1e-4]))
    return full_posterior(hyp, inputs, dx)
