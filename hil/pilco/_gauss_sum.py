"""The O(n^2) kernel of moment matching, with hand-written gradients.

``Q_ij = exp(qa_i + qb_j + za_i . (xb_j - mb))`` is the one n x m intermediate: in moment matching
``xb - mb`` is a support point's offset from the input mean, ``xb`` fixed by the model and ``mb``
the mean, so only the mean carries the second factor's gradient. Each function returns a scalar,
so its gradient is the incoming cotangent times a fixed set of reductions of Q. The differentiated
forward pass computes those the mean and the covariance need while Q is at hand (one n x m x D
contraction besides Q's own) and keeps them, O((n + m) D), as the residuals. The cotangents of
``xb`` and of the weight matrix need Q again: the backward pass rebuilds it, and when nothing
differentiates them (a policy search: they belong to the dynamics model) the compiler drops that
work as unused.
"""

from __future__ import annotations

from typing import Any

from hil.pilco._jax import jax, jnp


def _q(qa: Any, qb: Any, za: Any, zb: Any) -> Any:
    return jnp.exp(qa[:, None] + qb[None, :] + za @ zb.T)


@jax.custom_vjp
def bilinear_gauss(ba: Any, bb: Any, qa: Any, qb: Any, za: Any, xb: Any, mb: Any) -> Any:
    """``ba^T Q bb`` for ba (n,), bb (m,), qa (n,), qb (m,), za (n, D), xb (m, D), mb (D,)."""
    return ba @ _q(qa, qb, za, xb - mb) @ bb


def _bilinear_fwd(ba: Any, bb: Any, qa: Any, qb: Any, za: Any, xb: Any, mb: Any) -> tuple[Any, Any]:
    zb = xb - mb
    q = _q(qa, qb, za, zb)
    right = q @ jnp.concatenate([bb[:, None], bb[:, None] * zb], 1)  # (n, 1 + D): Q bb, Q (bb * zb)
    qt_ba = ba @ q
    return ba @ right[:, 0], (ba, bb, right, qt_ba, qa, qb, za, zb)


def _bilinear_bwd(res: Any, g: Any) -> tuple[Any, ...]:
    ba, bb, right, qt_ba, qa, qb, za, zb = res
    q_bb = right[:, 0]
    gba, gbb = g * ba, g * bb
    left = _q(qa, qb, za, zb).T @ (ba[:, None] * za)  # for xb's cotangent alone
    return (
        g * q_bb,
        g * qt_ba,
        gba * q_bb,
        gbb * qt_ba,
        gba[:, None] * right[:, 1:],
        gbb[:, None] * left,
        -za.T @ (gba * q_bb),
    )


bilinear_gauss.defvjp(_bilinear_fwd, _bilinear_bwd)


@jax.custom_vjp
def weighted_gauss(w: Any, qa: Any, qb: Any, za: Any, xb: Any, mb: Any) -> Any:
    """``sum_ij w_ij Q_ij`` for a weight matrix w (n, m)."""
    return jnp.sum(w * _q(qa, qb, za, xb - mb))


def _weighted_fwd(w: Any, qa: Any, qb: Any, za: Any, xb: Any, mb: Any) -> tuple[Any, Any]:
    zb = xb - mb
    wq = w * _q(qa, qb, za, zb)
    rows, cols = jnp.sum(wq, 1), jnp.sum(wq, 0)
    return jnp.sum(rows), (rows, cols, wq @ zb, w, qa, qb, za, zb)


def _weighted_bwd(res: Any, g: Any) -> tuple[Any, ...]:
    rows, cols, wq_zb, w, qa, qb, za, zb = res
    q = _q(qa, qb, za, zb)  # for the cotangents of w and xb alone
    return g * q, g * rows, g * cols, g * wq_zb, g * ((w * q).T @ za), -g * (za.T @ rows)


weighted_gauss.defvjp(_weighted_fwd, _weighted_bwd)
