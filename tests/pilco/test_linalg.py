"""Jitter, Cholesky and the specific errors for non-positive-definite or non-finite results."""

from __future__ import annotations

import numpy as np
import pytest

from hil.pilco._jax import jnp
from hil.pilco.errors import NonFiniteError, NotPositiveDefiniteError, NumericalError
from hil.pilco.gp import GPHyperparameters, full_posterior
from hil.pilco.linalg import MAX_JITTER, check_finite, cholesky, cholesky_np
from hil.pilco.moments import gp_moments_jit as gp_moments


def test_indefinite_matrix_raises_specific_error() -> None:
    bad = np.array([[1.0, 2.0], [2.0, 1.0]])  # eigenvalues 3 and -1
    with pytest.raises(NotPositiveDefiniteError, match="not positive definite.*-1"):
        cholesky_np(bad, what="test matrix")
    assert issubclass(NotPositiveDefiniteError, NumericalError)


def test_nan_matrix_raises() -> None:
    with pytest.raises(NotPositiveDefiniteError, match="NaN"):
        cholesky_np(np.array([[1.0, np.nan], [np.nan, 1.0]]))


def test_singular_psd_matrix_is_rescued_by_jitter() -> None:
    v = np.array([[1.0, 2.0, 3.0]])
    a = v.T @ v  # rank 1
    chol = cholesky_np(a)
    np.testing.assert_allclose(chol @ chol.T, a, atol=MAX_JITTER * 10)


def test_duplicate_inputs_without_noise_still_factorise() -> None:
    x = np.array([[0.0], [0.0], [1.0]])
    hyp = GPHyperparameters(np.array([[1.0]]), np.array([1.0]), np.array([0.0]))
    post = full_posterior(hyp, x, np.array([[1.0], [1.0], [0.0]]))
    assert np.all(np.isfinite(post.beta)) and np.all(np.isfinite(post.inv_k))


def test_traced_cholesky_of_bad_matrix_is_caught_not_silent() -> None:
    out = cholesky(jnp.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(NonFiniteError, match="not finite"):
        check_finite(out, what="cholesky")


def test_moments_with_injected_indefinite_input_covariance_are_flagged(toy_posterior) -> None:
    s = -4.0 * np.eye(3)  # not a covariance: traced Cholesky yields NaN, the host check raises
    mean, cov, c = gp_moments(toy_posterior, jnp.zeros(3), jnp.asarray(s))
    with pytest.raises(NonFiniteError):
        check_finite(cov, what="GP covariance")
