"""The O(n^2) kernels' hand-written gradients: stored Q and rebuilt Q agree with plain autodiff."""

from __future__ import annotations

import numpy as np
import pytest

import hil.pilco._gauss_sum as gs
from hil.pilco._jax import jax, jnp


def _inputs(n: int, m: int, d: int) -> tuple:
    rng = np.random.default_rng(4)
    return (jnp.asarray(rng.standard_normal(n)), jnp.asarray(rng.standard_normal(m)),
            jnp.asarray(0.1 * rng.standard_normal(n)), jnp.asarray(0.1 * rng.standard_normal(m)),
            jnp.asarray(0.3 * rng.standard_normal((n, d))), jnp.asarray(0.3 * rng.standard_normal((m, d))),
            jnp.asarray(rng.standard_normal((n, m))))


def _plain_bilinear(ba, bb, qa, qb, za, zb):  # noqa: ANN001, ANN202
    return ba @ jnp.exp(qa[:, None] + qb[None, :] + za @ zb.T) @ bb


def _plain_weighted(w, qa, qb, za, zb):  # noqa: ANN001, ANN202
    return jnp.sum(w * jnp.exp(qa[:, None] + qb[None, :] + za @ zb.T))


@pytest.mark.parametrize("limit", [0, 10**9], ids=["rebuilt", "stored"])
def test_gradients_equal_plain_autodiff_with_q_stored_or_rebuilt(monkeypatch: pytest.MonkeyPatch, limit: int) -> None:
    monkeypatch.setattr(gs, "STORE_LIMIT", limit)
    ba, bb, qa, qb, za, zb, w = _inputs(7, 5, 3)
    args = (ba, bb, qa, qb, za, zb)
    want = jax.grad(_plain_bilinear, argnums=tuple(range(6)))(*args)
    got = jax.grad(gs.bilinear_gauss, argnums=tuple(range(6)))(*args)
    for a, b in zip(got, want):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-12)
    wargs = (w, qa, qb, za, zb)
    want = jax.grad(_plain_weighted, argnums=tuple(range(5)))(*wargs)
    got = jax.grad(gs.weighted_gauss, argnums=tuple(range(5)))(*wargs)
    for a, b in zip(got, want):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-12)
