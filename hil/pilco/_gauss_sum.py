"""The O(n^2) kernel of moment matching, with hand-written gradients.

``Q_ij = exp(qa_i + qb_j + za_i . zb_j)`` is the one n x m intermediate. Autodiff of the plain
expression would keep (or remat) several of them per pair and per rollout step; here the backward
pass needs Q alone. Up to :data:`STORE_LIMIT` entries Q itself is the residual (the backward pass
is then matmuls only); above it, the residuals are O(n D) and the backward pass rebuilds Q (one more
exp and matmul), so memory stays bounded for large support sets and long horizons.
"""

from __future__ import annotations

from typing import Any

from hil.pilco._jax import jax, jnp


#: Largest n * m whose Q is kept for the backward pass (8 bytes an entry, per pair and rollout step).
#: Beyond about 100 x 100 the stored Qs of a whole rollout outgrow the caches, and writing them out
#: and reading them back costs more than the exp and matmul that rebuild them.
STORE_LIMIT = 10_000


def _q(qa: Any, qb: Any, za: Any, zb: Any) -> Any:
    return jnp.exp(qa[:, None] + qb[None, :] + za @ zb.T)


def _stored(qa: Any, qb: Any) -> bool:
    return int(qa.shape[0]) * int(qb.shape[0]) <= STORE_LIMIT


@jax.custom_vjp
def bilinear_gauss(ba: Any, bb: Any, qa: Any, qb: Any, za: Any, zb: Any) -> Any:
    """``ba^T Q bb`` for ba (n,), bb (m,), qa (n,), qb (m,), za (n, D), zb (m, D)."""
    return ba @ _q(qa, qb, za, zb) @ bb


def _bilinear_fwd(ba: Any, bb: Any, qa: Any, qb: Any, za: Any, zb: Any) -> tuple[Any, Any]:
    q = _q(qa, qb, za, zb)
    if _stored(qa, qb):
        return ba @ q @ bb, (ba, bb, za, zb, q)
    return ba @ q @ bb, (ba, bb, qa, qb, za, zb)


def _bilinear_bwd(res: Any, g: Any) -> tuple[Any, ...]:
    if len(res) == 5:  # Q stored
        ba, bb, za, zb, q = res
    else:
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
    q = _q(qa, qb, za, zb)
    if _stored(qa, qb):
        return jnp.sum(w * q), (w, za, zb, q)
    return jnp.sum(w * q), (w, qa, qb, za, zb)


def _weighted_bwd(res: Any, g: Any) -> tuple[Any, ...]:
    if len(res) == 4:  # Q stored
        w, za, zb, q = res
    else:
        w, qa, qb, za, zb = res
        q = _q(qa, qb, za, zb)
    wq = g * w * q
    return g * q, jnp.sum(wq, 1), jnp.sum(wq, 0), wq @ zb, wq.T @ za


weighted_gauss.defvjp(_weighted_fwd, _weighted_bwd)
