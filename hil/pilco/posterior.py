"""A GP posterior in the form moment matching needs (shared by the full GP, FITC and the RBF policy).

For the full GP the support points are the training inputs, ``beta = (K + sn2 I)^-1 y`` and
``inv_k = (K + sn2 I)^-1``. For FITC they are the inducing inputs, ``beta = Sigma^-1 Kmn Lambda^-1 y``
and ``inv_k = Kmm^-1 - Sigma^-1`` (so the same predictive-variance formula serves both). The RBF
policy has ``inv_k = None``: it is a deterministic GP with no latent variance.

A GP may have a linear prior mean ``A x + b`` (``mean_weights``, ``mean_bias``): ``beta`` is then
fitted to the targets' residuals from it, and far from the data the prediction returns to the
linear trend instead of to zero.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from hil.pilco.kernels import se_ard


class GPPosterior(NamedTuple):
    """Arrays of E independent SE-ARD GPs sharing n support points in D input dimensions.

    Attributes:
        support: (n, D) training or inducing inputs.
        beta: (E, n) weights of the predictive mean.
        inv_k: (E, n, n) matrix of the predictive variance ``sf2 - k^T inv_k k``, or None.
        lengthscales: (E, D).
        signal_var: (E,) sf^2.
        mean_weights: (E, D) A of the prior mean ``A x + b``, or None (a zero mean).
        mean_bias: (E,) b, or None.
    """

    support: Any
    beta: Any
    inv_k: Any
    lengthscales: Any
    signal_var: Any
    mean_weights: Any = None
    mean_bias: Any = None

    @property
    def n_outputs(self) -> int:
        """E."""
        return int(np.shape(self.lengthscales)[0])

    @property
    def input_dim(self) -> int:
        """D."""
        return int(np.shape(self.lengthscales)[1])


def pad_posterior(post: GPPosterior, size: int) -> GPPosterior:
    """Pad to ``size`` support points with zero weights: identical predictions, fixed array shapes.

    Padding keeps one compiled rollout for a growing data set (recompile only per bucket).
    """
    n = np.shape(post.support)[0]
    if size <= n:
        return post
    extra = size - n
    support = np.concatenate([np.asarray(post.support), np.zeros((extra, post.input_dim))])
    beta = np.concatenate([np.asarray(post.beta), np.zeros((post.n_outputs, extra))], axis=1)
    inv_k = None
    if post.inv_k is not None:
        inv_k = np.zeros((post.n_outputs, size, size))
        inv_k[:, :n, :n] = np.asarray(post.inv_k)
    return post._replace(support=support, beta=beta, inv_k=inv_k)


def bucket_size(n: int, step: int) -> int:
    """Smallest multiple of ``step`` that is >= n (at least ``step``)."""
    return max(step, int(np.ceil(n / step)) * step)


def predict_np(post: GPPosterior, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Predictive mean and latent variance at deterministic inputs (host side, numpy).

    Args:
        x: (N, D) test inputs.
    Returns:
        mean (N, E) and variance (N, E) of the latent function (no observation noise).
    """
    x = np.atleast_2d(np.asarray(x, dtype=np.float64))
    e = post.n_outputs
    means = linear_prior_mean(post.mean_weights, post.mean_bias, x, e)
    vars_ = np.empty((x.shape[0], e))
    for a in range(e):
        k = se_ard(x, np.asarray(post.support), np.asarray(post.lengthscales[a]), float(post.signal_var[a]), xp=np)
        means[:, a] += k @ np.asarray(post.beta[a])
        if post.inv_k is None:
            vars_[:, a] = 0.0
        else:
            vars_[:, a] = float(post.signal_var[a]) - np.einsum("ij,jk,ik->i", k, np.asarray(post.inv_k[a]), k)
    return means, vars_


def linear_prior_mean(weights: Any, bias: Any, x: np.ndarray, n_outputs: int) -> np.ndarray:
    """The prior mean (N, E) at inputs x (N, D): ``x A^T + b``, or zeros when ``weights`` is None."""
    if weights is None:
        return np.zeros((x.shape[0], n_outputs))
    return x @ np.asarray(weights).T + np.asarray(bias)
