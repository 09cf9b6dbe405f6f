"""The O(n^2) kernels' hand-written gradients agree with plain autodiff."""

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
            jnp.asarray(0.2 * rng.standard_normal(d)), jnp.asarray(rng.standard_normal((n, m))))


def _plain_bilinear(ba, bb, qa, qb, za, xb, mb):  # noqa: ANN001, ANN202
    return ba @ jnp.exp(qa[:, None] + qb[None, :] + za @ (xb - mb).T) @ bb


def _plain_weighted(w, qa, qb, za, xb, mb):  # noqa: ANN001, ANN202
    return jnp.sum(w * jnp.exp(qa[:, None] + qb[None, :] + za @ (xb - mb).T))


@pytest.mark.parametrize(("n", "m"), [(7, 5), (1, 6)])
def test_gradients_equal_plain_autodiff(n: int, m: int) -> None:
    ba, bb, qa, qb, za, xb, mb, w = _inputs(n, m, 3)
    for plain, kernel, args in ((_plain_bilinear, gs.bilinear_gauss, (ba, bb, qa, qb, za, xb, mb)),
                                (_plain_weighted, gs.weighted_gauss, (w, qa, qb, za, xb, mb))):
        every = tuple(range(len(args)))
        want = jax.grad(plain, argnums=every)(*args)
        got = jax.grad(kernel, argnums=every)(*args)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-12)


def test_a_jitted_gradient_of_the_mean_alone_equals_plain_autodiff() -> None:
    """The policy search's case: the model's weights and support fixed, so the compiler drops the
    backward pass's rebuild of Q; what is left must still be the mean's gradient."""
    ba, bb, qa, qb, za, xb, mb, w = _inputs(6, 9, 4)
    cases = ((lambda k, za, mb: k(ba, bb, qa, qb, za, xb, mb), gs.bilinear_gauss, _plain_bilinear),
             (lambda k, za, mb: k(w, qa, qb, za, xb, mb), gs.weighted_gauss, _plain_weighted))
    for call, kernel, plain in cases:
        got = jax.jit(jax.grad(lambda za, mb, c=call, k=kernel: c(k, za, mb), argnums=(0, 1)))(za, mb)
        want = jax.grad(lambda za, mb, c=call, p=plain: c(p, za, mb), argnums=(0, 1))(za, mb)
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-12)
