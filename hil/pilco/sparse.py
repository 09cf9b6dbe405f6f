"""FITC sparse GP: inducing-input selection and the posterior in moment-matching form."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from hil.pilco.kernels import se_ard
from hil.pilco.linalg import cho_solve_np, cholesky_np
from hil.pilco.posterior import GPPosterior


def select_inducing(x: np.ndarray, m: int, *, seed: int = 0) -> np.ndarray:
    """Pick ``m`` of the training inputs as inducing inputs by k-means++ seeding.

    Sampling proportional to the squared distance (on standardised inputs) spreads the points over
    the data the way k-means would, at O(n m) cost and without iterations.

    Args:
        x: (n, D) training inputs; m <= n.
    Returns:
        (m, D) inducing inputs (rows of x).
    """
    x = np.asarray(x, dtype=np.float64)
    n = x.shape[0]
    if m >= n:
        return x.copy()
    rng = np.random.default_rng(seed)
    xs = (x - x.mean(0)) / np.maximum(x.std(0), 1e-12)
    chosen = [int(rng.integers(n))]
    d2 = np.sum((xs - xs[chosen[0]]) ** 2, 1)
    for _ in range(m - 1):
        total = d2.sum()
        i = int(rng.choice(n, p=d2 / total)) if total > 0 else int(rng.integers(n))
        chosen.append(i)
        d2 = np.minimum(d2, np.sum((xs - xs[i]) ** 2, 1))
    return x[np.array(chosen)]


def fitc_posterior(
    lengthscales: np.ndarray,
    signal_var: np.ndarray,
    noise_var: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    z: np.ndarray,
) -> GPPosterior:
    """FITC posterior of E outputs on shared inducing inputs.

    ``Sigma = Kmm + Kmn Lambda^-1 Knm = Lm A Lm^T`` with ``A = I + V Lambda^-1 V^T``, ``V = Lm^-1 Kmn``;
    ``beta = Lm^-T A^-1 V Lambda^-1 y`` and ``inv_k = Kmm^-1 - Sigma^-1 = Lm^-T (I - A^-1) Lm^-1``.

    Args:
        lengthscales: (E, D); signal_var, noise_var: (E,).
        x: (n, D) inputs; y: (n, E) targets; z: (m, D) inducing inputs.
    Raises:
        NotPositiveDefiniteError: Kmm or A is not positive definite even with jitter.
    """
    e = lengthscales.shape[0]
    m = z.shape[0]
    beta = np.empty((e, m))
    inv_k = np.empty((e, m, m))
    eye = np.eye(m)
    for a in range(e):
        ls, sf2, sn2 = lengthscales[a], float(signal_var[a]), float(noise_var[a])
        lm = cholesky_np(se_ard(z, z, ls, sf2, xp=np), what=f"FITC Kmm (output {a})")
        v = sla.solve_triangular(lm, se_ard(z, x, ls, sf2, xp=np), lower=True, check_finite=False)
        lam = np.maximum(sf2 - np.sum(v * v, 0), 0.0) + sn2
        vl = v / np.sqrt(lam)
        la = cholesky_np(eye + vl @ vl.T, what=f"FITC A (output {a})")
        lm_inv = sla.solve_triangular(lm, eye, lower=True, check_finite=False)
        beta[a] = lm_inv.T @ cho_solve_np(la, v @ (y[:, a] / lam))
        inv_k[a] = lm_inv.T @ (eye - cho_solve_np(la, eye)) @ lm_inv
        inv_k[a] = 0.5 * (inv_k[a] + inv_k[a].T)
    return GPPosterior(z.copy(), beta, inv_k, lengthscales.copy(), signal_var.copy())
