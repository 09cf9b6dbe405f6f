"""The O(n^2) kernel of moment matching, with hand-written gradients that recompute instead of store.

``Q_ij = exp(qa_i + qb_j + za_i . zb_j)`` is formed, reduced and dropped; the backward pass rebuilds
it. Autodiff of the plain expression would keep (or remat) several n x n intermediates per pair and
per rollout step; here the residuals are O(n D) and the backward pass is one exp plus matmuls.
"""

from __future__ import annotations

from typing import Any

from hil.pilco._jax import jax, jnp


def _q(qa: Any, qb: Any, za: Any, zb: Any) -> Any:
    return jnp.exp(qa[:, None] + qb[None, :] + za @ zb.T)


@jax.custom_vjp
def bilinear_gauss(ba: Any, bb: Any, qa: Any, qb: Any, za: Any, zb: Any) -> Any:
    """``ba^T Q bb`` for ba (n,), bb (m,), qa (n,), qb (m,), za (n, D), zb (m, D)."""
    return ba @ _q(qa, qb, za, zb) @ bb


def _bilinear_fwd(ba: Any, bb: Any, qa: Any, qb: Any, za: Any, zb: Any) -> tuple[Any, Any]:
    return ba @ _q(qa, qb, za, zb) @ bb, (ba, bb, qa, qb, za, zb)


def _bilinear_bwd(res: Any, g: Any) -> tuple[Any, ...]:
    ba, bb, qa, qb, za, zb = res
    q = _q(qa, qb, za, zb)
    right = q @ jnp.concatenate([bb[:, None], bb[:, None] * zb], 1)  # (n, 1 + D)
    left = q.T @ jnp.concatenate([ba[:, None], ba[:, None] * za], 1)  # (m, 1 + D)
    gba, gbb = g * ba, g * bb
    return (
        g * right[:, 0],
        g * left[:, 0],
        gba * right[:, 0],
        gbb * left[:, 0],
        gba[:, None] * right[:, 1:],
        gbb[:, None] * left[:, 1:],
    )


bilinear_gauss.defvjp(_bilinear_fwd, _bilinear_bwd)


@jax.custom_vjp
def weighted_gauss(w: Any, qa: Any, qb: Any, za: Any, zb: Any) -> Any:
    """``sum_ij w_ij Q_ij`` for a weight matrix w (n, m)."""
    return jnp.sum(w * _q(qa, qb, za, zb))


def _weighted_fwd(w: Any, qa: Any, qb: Any, za: Any, zb: Any) -> tuple[Any, Any]:
    return jnp.sum(w * _q(qa, qb, za, zb)), (w, qa, qb, za, zb)


def _weighted_bwd(res: Any, g: Any) -> tuple[Any, ...]:
    w, qa, qb, za, zb = res
    q = _q(qa, qb, za, zb)
    wq = g * w * q
    return g * q, jnp.sum(wq, 1), jnp.sum(wq, 0), wq @ zb, wq.T @ za


weighted_gauss.defvjp(_weighted_fwd, _weighted_bwd)
