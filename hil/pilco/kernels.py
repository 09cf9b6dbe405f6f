"""The squared-exponential ARD kernel, k(x, y) only."""

from __future__ import annotations

from types import ModuleType
from typing import Any

from hil.pilco._jax import jnp


def se_ard(x1: Any, x2: Any, lengthscales: Any, signal_var: Any, *, xp: ModuleType = jnp) -> Any:
    """``sf2 * exp(-0.5 * sum_d ((x1_d - x2_d) / l_d)^2)``.

    Args:
        x1: (n, D) inputs.  x2: (m, D) inputs.
        lengthscales: (D,) positive.  signal_var: scalar sf^2.
        xp: ``jax.numpy`` (traced, default) or ``numpy`` (host-side posterior building).
    Returns:
        (n, m) Gram matrix.
    """
    a = x1 / lengthscales
    b = x2 / lengthscales
    d2 = xp.sum(a * a, 1)[:, None] + xp.sum(b * b, 1)[None, :] - 2.0 * a @ b.T
    return signal_var * xp.exp(-0.5 * xp.maximum(d2, 0.0))
