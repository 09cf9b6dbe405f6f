"""Saturating cost ``c(z) = 1 - exp(-0.5 (z - z*)^T W (z - z*))`` and its moments under N(m, S).

A scale mixture (MATLAB PILCO's ``cost.width`` array, "summed together") averages the cost over
widths ``w_k``, each with weights ``W / w_k^2``: the wide term has a slope far from the target, the
narrow one near it, where a single wide cost is flat to errors that still matter. A width may also
be one factor per cost dimension (weights ``W_ij / (w_ki w_kj)``): a term narrow in the errors that
must be held tight, as wide as the others elsewhere.

:class:`SaturatingCost` is numpy only (flown dives are scored with it, JAX not loaded); the moments
import JAX when first called.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.pilco.errors import ConfigError


@dataclass(frozen=True)
class SaturatingCost:
    """Target z* (K,), PSD weight matrix W (K, K), both in the cost space (see propagate), and the
    widths of the scale mixture (``(1.0,)``: the plain cost with W), each a number or K numbers.

    With angle states the cost space is ``[x, sin x_a, cos x_a]``; :func:`hil.pilco.policy_file.augment`
    maps a target state into it.
    """

    target: np.ndarray
    weights: np.ndarray
    widths: tuple[float | tuple[float, ...], ...] = (1.0,)

    def __post_init__(self) -> None:
        t = np.asarray(self.target, dtype=np.float64)
        w = np.asarray(self.weights, dtype=np.float64)
        if t.ndim != 1 or w.shape != (t.size, t.size):
            raise ConfigError(f"cost target (K,) and weights (K, K) disagree: {t.shape} vs {w.shape}")
        if not np.allclose(w, w.T) or np.linalg.eigvalsh(0.5 * (w + w.T))[0] < -1e-12:
            raise ConfigError("cost weights must be symmetric positive semi-definite")
        entries = list(self.widths) if isinstance(self.widths, (tuple, list, np.ndarray)) else [self.widths]
        widths = tuple(float(x) if np.ndim(x) == 0 else tuple(float(v) for v in np.ravel(x)) for x in entries)
        ok = all(np.size(x) in (1, t.size) and np.all(np.isfinite(x)) and np.all(np.asarray(x) > 0) for x in widths)
        if not widths or not ok:
            raise ConfigError(f"cost widths must be one or more widths > 0, each a number or {t.size} numbers, "
                              f"got {self.widths}")
        object.__setattr__(self, "target", t)
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "widths", widths)

    @property
    def weight_stack(self) -> np.ndarray:
        """(n_widths, K, K): W_ij / (w_ki w_kj) for each width, what the rollouts take."""
        scale = np.stack([np.broadcast_to(np.asarray(w, float), self.target.shape) for w in self.widths])
        return self.weights[None] / (scale[:, :, None] * scale[:, None, :])

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Cost at deterministic points z (..., K) (numpy), averaged over the widths."""
        d = np.asarray(z, float) - self.target
        quad = np.einsum("...i,kij,...j->...k", d, self.weight_stack, d)
        return 1.0 - np.mean(np.exp(-0.5 * quad), axis=-1)


def _expected_exp(d: Any, s: Any, w: Any) -> Any:
    """``E[exp(-0.5 (z - z*)^T W (z - z*))] = |I + S W|^-1/2 exp(-0.5 d^T W (I + S W)^-1 d)``."""
    from hil.pilco._jax import jnp

    k = d.shape[0]
    a = jnp.eye(k) + s @ w
    wa = jnp.linalg.solve(a.T, w.T).T  # W (I + S W)^-1, symmetric
    _, logdet = jnp.linalg.slogdet(a)
    return jnp.exp(-0.5 * d @ wa @ d - 0.5 * logdet)


def saturating_cost_moments(m: Any, s: Any, target: Any, weights: Any) -> tuple[Any, Any]:
    """Mean and variance of the saturating cost at z ~ N(m, S), or of the average of several.

    Args:
        m: (K,), s: (K, K), target: (K,); weights: (K, K), or (n, K, K) for the mean of n costs.
    Returns:
        (E[c], Var[c]). A product of two exponentials is one with the summed weights, so
        ``E[c_k c_l]`` uses the same formula with ``W_k + W_l`` (2W for one cost).
    """
    d = m - target
    stack = weights if weights.ndim == 3 else weights[None]
    n = stack.shape[0]
    e = [_expected_exp(d, s, stack[k]) for k in range(n)]
    var = 0.0
    for k in range(n):
        for j in range(k, n):
            cov = _expected_exp(d, s, stack[k] + stack[j]) - e[k] * e[j]
            var = var + (cov if j == k else 2.0 * cov)
    return 1.0 - sum(e) / n, var / n**2
