"""Jitter and Cholesky in one place, for the host (numpy) side and the traced (JAX) side.

Training and prediction share :data:`JITTER`, so they never disagree about the regularised matrix.
Inside ``jit`` an exception cannot be raised; traced code adds the fixed jitter and host-side
wrappers turn a resulting NaN into :class:`NonFiniteError` with :func:`check_finite`.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from hil.pilco._jax import jnp, jsl
from hil.pilco.errors import NonFiniteError, NotPositiveDefiniteError

#: Relative jitter (times the mean diagonal) added before every traced Cholesky.
JITTER = 1e-10
#: Largest relative jitter the host-side escalation may add before giving up.
MAX_JITTER = 1e-5


def cholesky_np(a: np.ndarray, *, what: str = "matrix") -> np.ndarray:
    """Lower Cholesky factor of a symmetric (n, n) matrix, escalating jitter if needed.

    Tries the relative jitter JITTER, 10*JITTER, ... up to MAX_JITTER times the mean diagonal.

    Raises:
        NotPositiveDefiniteError: ``a`` is not finite, not square, or not positive definite even
            with the largest jitter (``what`` names it in the message).
    """
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        raise NotPositiveDefiniteError(f"{what}: expected a square matrix, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise NotPositiveDefiniteError(f"{what}: contains NaN or inf")
    a = 0.5 * (a + a.T)
    scale = max(float(np.mean(np.abs(np.diag(a)))), 1e-300)
    rel = JITTER
    while rel <= MAX_JITTER * (1 + 1e-9):
        try:
            return np.linalg.cholesky(a + rel * scale * np.eye(a.shape[0]))
        except np.linalg.LinAlgError:
            rel *= 10.0
    min_eig = float(np.linalg.eigvalsh(a)[0])
    raise NotPositiveDefiniteError(
        f"{what} ({a.shape[0]}x{a.shape[0]}) is not positive definite: smallest eigenvalue "
        f"{min_eig:.3g}, still failing with relative jitter {MAX_JITTER:g}"
    )


def cho_solve_np(chol: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``A x = b`` given the lower Cholesky factor of A (host side)."""
    return sla.cho_solve((chol, True), b, check_finite=False)


def cholesky(a: jnp.ndarray) -> jnp.ndarray:
    """Traced lower Cholesky factor of a symmetric (n, n) matrix with the fixed relative jitter.

    A non-positive-definite input gives NaN; callers check with :func:`check_finite` on the host.
    """
    n = a.shape[-1]
    a = 0.5 * (a + jnp.swapaxes(a, -1, -2))
    scale = jnp.mean(jnp.abs(jnp.diagonal(a, axis1=-2, axis2=-1)), axis=-1)[..., None, None]
    return jnp.linalg.cholesky(a + JITTER * scale * jnp.eye(n))


def cho_solve(chol: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """Traced solve of ``A x = b`` given the lower Cholesky factor of A."""
    return jsl.cho_solve((chol, True), b)


def tri_solve(chol: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """Traced ``L^-1 b`` for a lower-triangular L (never an explicit inverse)."""
    return jsl.solve_triangular(chol, b, lower=True)


def half_logdet(chol: jnp.ndarray) -> jnp.ndarray:
    """``0.5 * log|A|`` from the lower Cholesky factor of A."""
    return jnp.sum(jnp.log(jnp.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)


def check_pd_np(a: np.ndarray, *, what: str) -> np.ndarray:
    """Validate a user-supplied covariance (symmetric, PD up to jitter); return it symmetrised.

    Raises:
        NotPositiveDefiniteError: as :func:`cholesky_np`.
    """
    cholesky_np(a, what=what)
    a = np.asarray(a, dtype=np.float64)
    return 0.5 * (a + a.T)


def check_finite(value: object, *, what: str) -> None:
    """Raise :class:`NonFiniteError` if any entry of ``value`` (array or pytree leaf) is NaN/inf."""
    arr = np.asarray(value, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise NonFiniteError(
            f"{what} is not finite ({bad} of {arr.size} entries NaN/inf); a covariance or kernel "
            "matrix was probably not positive definite"
        )
