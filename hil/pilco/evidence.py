"""Evidence objectives as plain functions ``(raw hyperparameters, data) -> scalar``, one GP output.

Raw vector layout (length D + 2): ``[log l_1..l_D, log sf2, log(sn2 - noise_floor)]``, mapped by
:mod:`hil.pilco.params`. Both objectives add Deisenroth's hypCurb penalty, which keeps lengthscales
within ``lengthscale_curb`` times the input std and the signal-to-noise ratio below ``snr_curb``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.pilco._jax import jnp
from hil.pilco.errors import NotPositiveDefiniteError
from hil.pilco.kernels import se_ard
from hil.pilco.linalg import cho_solve, cho_solve_np, cholesky, cholesky_np, half_logdet, tri_solve
from hil.pilco.params import POSITIVE, Positive


@dataclass(frozen=True)
class Curb:
    """hypCurb settings (MATLAB PILCO train.m: ls 100, snr 500-1000, power 30) and the noise floor.

    ``noise_floor`` is a noise variance in the units of the targets the evidence sees: ``fit_gp``
    standardises each output first (``GPFitConfig.standardise``), so there it is relative to the
    output's variance.
    """

    noise_floor: float = 1e-4
    lengthscale: float = 100.0
    snr: float = 1000.0
    power: int = 30


def unpack_raw(raw: Any, curb: Curb) -> tuple[Any, Any, Any]:
    """Raw (D + 2,) -> lengthscales (D,), signal variance, noise variance (>= noise floor)."""
    noise = Positive(curb.noise_floor)
    return POSITIVE.forward(raw[:-2]), POSITIVE.forward(raw[-2]), noise.forward(raw[-1])


def pack_raw(lengthscales: np.ndarray, signal_var: float, noise_var: float, curb: Curb) -> np.ndarray:
    """Inverse of :func:`unpack_raw` (host side)."""
    noise = Positive(curb.noise_floor)
    return np.concatenate([POSITIVE.inverse(lengthscales), [POSITIVE.inverse(signal_var)], [noise.inverse(noise_var)]])


def curb_penalty(lengthscales: Any, signal_var: Any, noise_var: Any, input_std: Any, curb: Curb) -> Any:
    """hypCurb: ``sum(((log l - log std) / log c_l)^p) + ((log sf - log sn) / log c_snr)^p``.

    About 1 at the curb, negligible inside, very steep outside (p = 30).
    """
    p = curb.power
    ls_term = jnp.sum(((jnp.log(lengthscales) - jnp.log(input_std)) / np.log(curb.lengthscale)) ** p)
    snr_term = ((0.5 * (jnp.log(signal_var) - jnp.log(noise_var))) / np.log(curb.snr)) ** p
    return ls_term + snr_term


def negative_log_evidence(raw: Any, x: Any, y: Any, mask: Any, input_std: Any, curb: Curb) -> Any:
    """Full-GP negative log marginal likelihood plus the curb penalty.

    Args:
        raw: (D + 2,) unconstrained hyperparameters.
        x: (n, D) inputs, y: (n,) targets, possibly padded; mask: (n,) 1 for real rows, 0 for padding.
            A padded row gets an identity block and y = 0, which leaves the value unchanged.
        input_std: (D,) std of the real inputs (the lengthscale curb's reference).
    Returns:
        scalar (nats).
    """
    ls, sf2, sn2 = unpack_raw(raw, curb)
    mm = mask[:, None] * mask[None, :]
    k = se_ard(x, x, ls, sf2) * mm + jnp.diag(mask * sn2 + (1.0 - mask))
    chol = cholesky(k)
    ym = y * mask
    alpha = cho_solve(chol, ym)
    n_real = jnp.sum(mask)
    nlml = 0.5 * ym @ alpha + half_logdet(chol) + 0.5 * n_real * np.log(2.0 * np.pi)
    return nlml + curb_penalty(ls, sf2, sn2, input_std, curb)


def fitc_negative_log_evidence(raw: Any, x: Any, y: Any, z: Any, input_std: Any, curb: Curb) -> Any:
    """FITC negative log marginal likelihood (inducing inputs ``z`` (m, D) fixed) plus the curb.

    Uses ``Q + Lambda`` with ``Q = Knm Kmm^-1 Kmn`` and ``Lambda = diag(Knn - Q) + sn2``; the
    Woodbury form costs O(n m^2).
    """
    return _sparse_negative_log_evidence(raw, x, y, z, input_std, curb, titsias=False)


def vfe_negative_log_evidence(raw: Any, x: Any, y: Any, z: Any, input_std: Any, curb: Curb) -> Any:
    """Titsias' variational bound (VFE), negated, plus the curb: ``Q + sn2 I`` and the penalty
    ``tr(Knn - Q) / (2 sn2)``, at the same O(n m^2).

    FITC's ``Lambda`` can absorb the noise in ``diag(Knn - Q)``, so its evidence tends to learn too
    little noise and too much confidence where the inducing inputs are sparse (Bauer, van der Wilk
    and Rasmussen 2016); the bound's trace term prices what the inducing inputs do not explain instead.
    """
    return _sparse_negative_log_evidence(raw, x, y, z, input_std, curb, titsias=True)


def _sparse_negative_log_evidence(raw: Any, x: Any, y: Any, z: Any, input_std: Any, curb: Curb, *,
                                  titsias: bool) -> Any:
    ls, sf2, sn2 = unpack_raw(raw, curb)
    n = x.shape[0]
    lm = cholesky(se_ard(z, z, ls, sf2))
    v = tri_solve(lm, se_ard(z, x, ls, sf2))  # (m, n)
    unexplained = jnp.maximum(sf2 - jnp.sum(v * v, 0), 0.0)  # diag(Knn - Q)
    lam = jnp.full(n, sn2) if titsias else unexplained + sn2
    vl = v / jnp.sqrt(lam)
    la = cholesky(jnp.eye(z.shape[0]) + vl @ vl.T)
    c = tri_solve(la, vl @ (y / jnp.sqrt(lam)))
    quad = jnp.sum(y * y / lam) - c @ c
    nlml = 0.5 * quad + 0.5 * jnp.sum(jnp.log(lam)) + half_logdet(la) + 0.5 * n * np.log(2.0 * np.pi)
    if titsias:
        nlml = nlml + 0.5 * jnp.sum(unexplained) / sn2
    return nlml + curb_penalty(ls, sf2, sn2, input_std, curb)


def negative_log_evidence_np(
    raw: np.ndarray, x: np.ndarray, y: np.ndarray, input_std: np.ndarray, curb: Curb
) -> tuple[float, np.ndarray]:
    """Value and analytic gradient of :func:`negative_log_evidence` (unpadded), on the host.

    ``d nlml / d theta = 0.5 tr((K^-1 - alpha alpha^T) dK/dtheta)`` with LAPACK Cholesky solves:
    XLA's CPU triangular solve with n right-hand sides (inside JAX's Cholesky gradient) is orders
    of magnitude slower at n ~ 1000. Used by :func:`hil.pilco.gp.fit_gp` for the full GP.

    Returns:
        (value, gradient (D + 2,)); (inf, zeros) if K is not positive definite even with jitter.
    """
    n, d = x.shape
    noise = Positive(curb.noise_floor)
    with np.errstate(over="ignore"):
        ls, sf2, sn2 = np.exp(raw[:-2]), float(np.exp(raw[-2])), float(noise.floor + np.exp(raw[-1]))
    # An L-BFGS-B line search can step so far that a lengthscale underflows or overflows: such a
    # point is reported as infeasible, like a Gram matrix that is not positive definite.
    if not (np.all(np.isfinite(ls)) and np.all(ls > 0.0) and math.isfinite(sf2) and sf2 > 0.0 and math.isfinite(sn2)):
        return float("inf"), np.zeros_like(raw)
    try:
        with np.errstate(over="raise", divide="raise", invalid="raise"):
            kf = se_ard(x, x, ls, sf2, xp=np)
    except FloatingPointError:
        return float("inf"), np.zeros_like(raw)
    try:
        chol = cholesky_np(kf + sn2 * np.eye(n), what="GP Gram matrix")
    except NotPositiveDefiniteError:
        return float("inf"), np.zeros_like(raw)
    alpha = cho_solve_np(chol, y)
    value = 0.5 * y @ alpha + np.sum(np.log(np.diag(chol))) + 0.5 * n * np.log(2.0 * np.pi)
    a = cho_solve_np(chol, np.eye(n)) - np.outer(alpha, alpha)
    b = a * kf
    xs = x / ls
    # sum_ij B_ij (x_id - x_jd)^2 / l_d^2 = 2 (xs_d^2 . rowsum B - xs_d^T B xs_d), B symmetric
    g_ls = np.sum(xs * xs * b.sum(1)[:, None], 0) - np.einsum("id,ij,jd->d", xs, b, xs)
    grad = np.concatenate([g_ls, [0.5 * np.sum(b)], [0.5 * np.trace(a) * (sn2 - noise.floor)]])
    # hypCurb penalty and its gradient in the raw coordinates
    p = curb.power
    t_ls = (raw[:-2] - np.log(input_std)) / np.log(curb.lengthscale)
    t_snr = 0.5 * (np.log(sf2) - np.log(sn2)) / np.log(curb.snr)
    value += np.sum(t_ls**p) + t_snr**p
    grad[:-2] += p * t_ls ** (p - 1) / np.log(curb.lengthscale)
    dsnr = p * t_snr ** (p - 1) * 0.5 / np.log(curb.snr)
    grad[-2] += dsnr
    grad[-1] -= dsnr * (sn2 - noise.floor) / sn2
    return float(value), grad
