"""Exact moment matching at Gaussian inputs x ~ N(m, S) (Deisenroth 2010, TPAMI 2015).

Every function returns ``(M, V, C)``: output mean, output covariance and ``C = S^-1 cov[x, f]``
(PILCO's convention; by Stein's lemma ``C = E[df/dx]^T``). ``C`` lets a caller chain through a
sub-selection p of a larger Gaussian vector z: ``cov[z, f] = cov[z, p] C``, without any inverse.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hil.pilco._gauss_sum import bilinear_gauss, weighted_gauss
from hil.pilco._jax import jax, jnp
from hil.pilco.linalg import cho_solve, cholesky, half_logdet
from hil.pilco.posterior import GPPosterior

Moments = tuple[Any, Any, Any]


def variance_weights(post: GPPosterior) -> Any:
    """(E, n, n) ``beta_a beta_a^T - inv_k_a``: E[f_a^2] and the trace term of V_aa in one weighted sum.

    Constant for a model; a rollout computes it once, outside the time loop.
    """
    beta = jnp.asarray(post.beta)
    return beta[:, :, None] * beta[:, None, :] - jnp.asarray(post.inv_k)


def gp_moments(post: GPPosterior, m: Any, s: Any, *, latent_variance: bool = True, weights: Any = None) -> Moments:
    """Predictive moments of E GPs at x ~ N(m, S).

    Args:
        post: posterior with n support points in D dims (``inv_k`` may be None iff not latent).
        m: (D,) input mean.  s: (D, D) input covariance (PSD).
        latent_variance: add ``sf2 - tr(inv_k Q)`` (a probabilistic GP); False for the RBF policy.
        weights: precomputed :func:`variance_weights` (else computed here).
    Returns:
        M (E,), V (E, E), C (D, E).
    """
    x, beta, ls, sf2 = (jnp.asarray(a) for a in (post.support, post.beta, post.lengthscales, post.signal_var))
    e, d = ls.shape
    nu = x - m
    iell = 1.0 / ls
    eye = jnp.eye(d)

    def mean_one(il: Any, b: Any, sf: Any) -> tuple[Any, Any]:
        # (S + Lambda)^-1 = L^-1/2 (L^-1/2 S L^-1/2 + I)^-1 L^-1/2 keeps the solve well scaled
        chol = cholesky(il[:, None] * s * il[None, :] + eye)
        # solve against the D x D identity, then one (n, D) matmul: XLA's CPU triangular solve with
        # n right-hand sides is ~30x slower than this
        t = (nu * il) @ cho_solve(chol, eye) * il
        q = sf * jnp.exp(-0.5 * jnp.sum(nu * t, 1) - half_logdet(chol))
        bq = b * q
        return jnp.sum(bq), t.T @ bq

    mean, c_t = jax.vmap(mean_one)(iell, beta, sf2)

    # (E, n, D): Lambda_a^-1 nu_i as Lambda_a^-1 x_i - Lambda_a^-1 m, the form the kernels take
    # (the first part fixed by the model, so that the mean alone carries the gradient)
    xs, ms = x[None] * (iell**2)[:, None, :], m[None] * iell**2
    ii = xs - ms[:, None, :]
    logk = jnp.log(sf2)[:, None] - 0.5 * jnp.sum(nu[None] * ii, -1)  # (E, n): log k_a(x_i, m)

    def q_terms(il_a: Any, il_b: Any, ii_a: Any, ii_b: Any, lk_a: Any, lk_b: Any) -> tuple[Any, Any, Any]:
        # log Q_ij = qa_i + qb_j + za_i . ii_b_j. R = S (La^-1 + Lb^-1) + I and
        # R^-1 S = S - S G (G S G + I)^-1 G S with G = diag(sqrt(.)): symmetric, Cholesky-only;
        # |R| = |G S G + I| goes into qa.
        g = jnp.sqrt(il_a**2 + il_b**2)
        chol = cholesky(g[:, None] * s * g[None, :] + eye)
        sg = s * g[None, :]
        t = s - sg @ cho_solve(chol, sg.T)
        za, zb = ii_a @ t, ii_b @ t
        qa = lk_a + 0.5 * jnp.sum(za * ii_a, 1) - half_logdet(chol)
        qb = lk_b + 0.5 * jnp.sum(zb * ii_b, 1)
        return qa, qb, za

    def diag_pair(il: Any, ii_a: Any, xs_a: Any, ms_a: Any, lk: Any, w: Any) -> Any:
        qa, qb, za = q_terms(il, il, ii_a, ii_a, lk, lk)
        if latent_variance:  # w = beta beta^T - inv_k: E[f_a^2] and the trace term in one sum
            return weighted_gauss(w, qa, qb, za, xs_a, ms_a)
        return bilinear_gauss(w, w, qa, qb, za, xs_a, ms_a)

    if latent_variance:
        w_diag = variance_weights(post) if weights is None else weights
    else:
        w_diag = beta
    # vmap over pairs: an unrolled loop ran 7 % faster but compiled 50 % slower
    ee_d = jax.vmap(diag_pair)(iell, ii, xs, ms, logk, w_diag)
    cov = jnp.diag(ee_d)
    if e > 1:  # symmetric E^2 term: only the E(E-1)/2 pairs a < b are computed
        ia, ib = np.triu_indices(e, 1)

        def off_pair(il_a: Any, il_b: Any, ii_a: Any, ii_b: Any, xs_b: Any, ms_b: Any, lk_a: Any, lk_b: Any,
                     b_a: Any, b_b: Any) -> Any:
            qa, qb, za = q_terms(il_a, il_b, ii_a, ii_b, lk_a, lk_b)
            return bilinear_gauss(b_a, b_b, qa, qb, za, xs_b, ms_b)

        ee_o = jax.vmap(off_pair)(iell[ia], iell[ib], ii[ia], ii[ib], xs[ib], ms[ib], logk[ia], logk[ib], beta[ia],
                                  beta[ib])
        cov = cov.at[ia, ib].set(ee_o).at[ib, ia].set(ee_o)
    cov = cov - jnp.outer(mean, mean)
    if latent_variance:
        cov = cov + jnp.diag(sf2)
    c = c_t.T
    if post.mean_weights is not None:  # f = A x + b + g: cov[A x, g] = A S C_g, S^-1 cov[x, A x] = A^T
        a = jnp.asarray(post.mean_weights)
        a_s = a @ s
        cross = a_s @ c
        mean = mean + a @ m + jnp.asarray(post.mean_bias)
        cov = cov + a_s @ a.T + cross + cross.T
        c = c + a.T
    return mean, 0.5 * (cov + cov.T), c


#: Compiled :func:`gp_moments` (probabilistic GP), for host-side callers and tests.
gp_moments_jit = jax.jit(gp_moments, static_argnames=("latent_variance",))


def sin_moments(m: Any, s: Any, idx: Any, phase: Any, amp: Any) -> Moments:
    """Moments of ``y_k = amp_k sin(x_{idx_k} + phase_k)`` at x ~ N(m, S) (gSin / gTrig).

    Args:
        m: (D,), s: (D, D); idx: (K,) int indices (repeats allowed); phase, amp: (K,).
    Returns:
        M (K,), V (K, K), C (D, K).
    """
    idx = np.asarray(idx)
    mi = m[idx] + phase
    si = s[idx][:, idx]
    sd = jnp.diag(si)
    ed = jnp.exp(-0.5 * sd)
    mean = amp * ed * jnp.sin(mi)
    ssum = sd[:, None] + sd[None, :]
    e_minus = jnp.exp(-0.5 * (ssum - 2.0 * si)) * jnp.cos(mi[:, None] - mi[None, :])
    e_plus = jnp.exp(-0.5 * (ssum + 2.0 * si)) * jnp.cos(mi[:, None] + mi[None, :])
    cov = jnp.outer(amp, amp) * 0.5 * (e_minus - e_plus) - jnp.outer(mean, mean)
    k = idx.shape[0]
    c = jnp.zeros((m.shape[0], k)).at[idx, np.arange(k)].set(amp * ed * jnp.cos(mi))
    return mean, 0.5 * (cov + cov.T), c


def squash_moments(m: Any, s: Any, u_max: Any) -> Moments:
    """Sine saturation ``u = u_max sin(x)`` of an (F,) Gaussian (gSin)."""
    f = m.shape[0]
    return sin_moments(m, s, np.arange(f), jnp.zeros(f), u_max)


_GL = np.polynomial.legendre.leggauss(32)
_REACH = 8.0  # sd: the normal's mass beyond it is below 1e-15


def _gauss_legendre(z_lo: Any, z_hi: Any) -> tuple[Any, Any]:
    """Nodes z (..., n) on [z_lo, z_hi] in standard units and their weights times the standard
    normal density (standard units, so that a tiny sd loses no digits to ``hi - lo``)."""
    half, mid = 0.5 * (z_hi - z_lo), 0.5 * (z_hi + z_lo)
    z = mid[..., None] + half[..., None] * _GL[0]
    return z, half[..., None] * _GL[1] * jnp.exp(-0.5 * z * z) / np.sqrt(2.0 * np.pi)


_ORDER = 12  # Hermite terms of the pair covariances; the rest of each variance goes on the diagonal


def clipped_sin_moments(m: Any, s: Any, u_max: Any) -> Moments:
    """Saturation ``u = u_max sin(clip(x, -pi/2, pi/2))`` of an (F,) Gaussian, by quadrature.

    The sine without the clip turns back past its peak; clipped, it holds the full action there
    (monotonic), and has no closed-form moments. The map is elementwise:
    - each mean, variance and slope ``E[g']`` (``C = diag(E[u'])``, Stein's lemma) is a 1-D
      Gauss-Legendre quadrature over the part of the clip window within reach of the mean, the
      flat tails' mass from the normal CDF; exact to quadrature error however wide the input.
      (Gauss-Hermite nodes spread with the sd: at a few rad one or two fell inside the window, the
      variance and slope came out inconsistent and a rollout's state-action covariance indefinite.)
    - each covariance is Mehler's expansion, ``sum_k rho^k / k! A_ik A_jk`` with the Hermite
      coefficients ``A_ik = E[g_i He_k(z_i)]`` from the same nodes (the tails in closed form) and
      ``A_i1 = sd_i E[g_i']``. Every term is positive semi-definite, the truncated rest of each
      variance is added on the diagonal, and the first term is ``C^T S C``: the joint covariance of
      input and output is positive semi-definite by construction.
    """
    a = np.pi / 2
    sd = jnp.sqrt(jnp.maximum(jnp.diag(s), 1e-18))
    z_lo, z_hi = (-a - m) / sd, (a - m) / sd
    z, w = _gauss_legendre(jnp.clip(z_lo, -_REACH, _REACH), jnp.clip(z_hi, -_REACH, _REACH))
    x = m[:, None] + sd[:, None] * z
    sin_x = jnp.sin(x)
    p_hi, p_lo = jax.scipy.stats.norm.cdf(-z_hi), jax.scipy.stats.norm.cdf(z_lo)
    mean = jnp.sum(w * sin_x, -1) + p_hi - p_lo
    var = jnp.maximum(jnp.sum(w * sin_x * sin_x, -1) + p_hi + p_lo - mean * mean, 0.0)
    slope = jnp.sum(w * jnp.cos(x), -1)
    # Hermite coefficients: inside the window by the nodes; a tail where g = +-1 contributes
    # He_{k-1}(z_edge) phi(z_edge) (the tail integral of He_k phi), on either side with a plus sign.
    edges = jnp.clip(jnp.stack([z_lo, z_hi]), -30.0, 30.0)
    phi = jnp.exp(-0.5 * edges * edges) / np.sqrt(2.0 * np.pi)
    he_prev, he = jnp.ones_like(z), z  # He_0, He_1 at the nodes
    edge_prev, edge = jnp.ones_like(edges), edges  # He_0, He_1 at the window's edges
    eye = jnp.eye(m.shape[0], dtype=bool)
    rho = jnp.where(eye, 1.0, jnp.clip(s / (sd[:, None] * sd[None, :]), -1.0, 1.0))
    coef = sd * slope  # A_1 = E[g z] = sd E[g']
    cov = jnp.outer(coef, coef) * rho
    diag = coef * coef
    factorial = 1.0
    for k in range(2, _ORDER + 1):
        he_prev, he = he, z * he - (k - 1) * he_prev
        coef = jnp.sum(w * he * sin_x, -1) + jnp.sum(edge * phi, 0)  # edge holds He_{k-1}
        edge_prev, edge = edge, edges * edge - (k - 1) * edge_prev
        factorial *= k
        cov = cov + jnp.outer(coef, coef) * rho**k / factorial
        diag = diag + coef * coef / factorial
    cov = cov + jnp.diag(jnp.maximum(var - diag, 0.0))  # the variance beyond the truncation
    scale = jnp.outer(u_max, u_max)
    return u_max * mean, scale * cov, jnp.diag(u_max * slope)


def sat_moments(m: Any, s: Any, u_max: Any) -> Moments:
    """Saturation ``u = u_max (9 sin x + sin 3x) / 8`` of an (F,) Gaussian (MATLAB PILCO's gSat).

    Flatter than a sine near +-pi/2 (full force over a wider band of x) and steeper at 0.
    Moments of ``y = [x, 3x]`` under the sine, then the weighted sum of the two halves.
    """
    f = m.shape[0]
    eye = jnp.eye(f)
    lift = jnp.concatenate([eye, 3.0 * eye], axis=1)  # (F, 2F): x -> [x, 3x]
    amp = jnp.concatenate([9.0 * u_max, u_max]) / 8.0
    m2, v2, c2 = sin_moments(lift.T @ m, lift.T @ s @ lift, np.arange(2 * f), jnp.zeros(2 * f), amp)
    total = jnp.concatenate([eye, eye], axis=1)  # (F, 2F): sum the two halves
    # C = S^-1 cov[x, u]: by Stein's lemma E[du/dx] = lift E[du/dy], so no inverse of the singular lifted S
    return total @ m2, total @ v2 @ total.T, lift @ c2 @ total.T


def trig_moments(m: Any, s: Any, angle_idx: tuple[int, ...]) -> Moments:
    """Moments of ``[sin x_a..., cos x_a...]`` for the angle indices (gTrig); cos x = sin(x + pi/2)."""
    k = len(angle_idx)
    idx = np.asarray(tuple(angle_idx) * 2)
    phase = jnp.asarray(np.r_[np.zeros(k), np.full(k, np.pi / 2)])
    return sin_moments(m, s, idx, phase, jnp.ones(2 * k))


def augment_moments(m: Any, s: Any, angle_idx: tuple[int, ...]) -> tuple[Any, Any]:
    """Joint Gaussian of ``z = [x, sin x_a, cos x_a]`` (D + 2k); ``z = x`` without angles."""
    if not angle_idx:
        return m, s
    mt, vt, ct = trig_moments(m, s, angle_idx)
    cross = s @ ct
    mz = jnp.concatenate([m, mt])
    sz = jnp.block([[s, cross], [cross.T, vt]])
    return mz, sz


def bounded_moments(m: Any, s: Any, bounds: tuple[float, ...]) -> tuple[Any, Any, Any]:
    """Joint Gaussian of ``p'``: p ~ N(m, S) with each entry j of ``bounds[j] > 0`` replaced by
    ``b_j sin(clip(p_j / b_j, -pi/2, pi/2))`` (slope 1 at 0, flat at +-b_j beyond +-pi b_j / 2).

    Returns the mean, the covariance and ``G = S^-1 cov[p, p']`` (a chain factor: a map f of p'
    with ``C' = S'^-1 cov[p', f]`` has ``C = G C'`` as seen from p). Each bounded entry depends on
    its own input only, so ``cov[p, y_j] = S[:, j] E[y_j']`` (Stein), and ``G`` is the identity
    with the slopes on the bounded diagonal.
    """
    all_b = np.asarray(bounds, float)
    idx = np.flatnonzero(all_b > 0.0)
    if idx.size == 0:
        return m, s, None
    b = jnp.asarray(all_b[idx])
    my, vy, cy = clipped_sin_moments(m[idx] / b, s[np.ix_(idx, idx)] / jnp.outer(b, b), b)
    g = jnp.eye(m.shape[0], dtype=m.dtype).at[idx, idx].set(jnp.diag(cy) / b)
    # G^T S G is the first Mehler term everywhere; the bounded block takes the full one (PSD on top)
    s2 = (g.T @ s @ g).at[np.ix_(idx, idx)].set(vy)
    return m.at[idx].set(my), s2, g
