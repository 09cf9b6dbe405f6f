"""Saturating cost ``c(z) = 1 - exp(-0.5 (z - z*)^T W (z - z*))`` and its moments under N(m, S)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hil.pilco._jax import jnp
from hil.pilco.errors import ConfigError


@dataclass(frozen=True)
class SaturatingCost:
    """Target z* (K,) and PSD weight matrix W (K, K), both in the cost space (see propagate).

    With angle states the cost space is ``[x, sin x_a, cos x_a]``; :func:`hil.pilco.policy_file.augment`
    maps a target state into it.
    """

    target: np.ndarray
    weights: np.ndarray

    def __post_init__(self) -> None:
        t = np.asarray(self.target, dtype=np.float64)
        w = np.asarray(self.weights, dtype=np.float64)
        if t.ndim != 1 or w.shape != (t.size, t.size):
            raise ConfigError(f"cost target (K,) and weights (K, K) disagree: {t.shape} vs {w.shape}")
        if not np.allclose(w, w.T) or np.linalg.eigvalsh(0.5 * (w + w.T))[0] < -1e-12:
            raise ConfigError("cost weights must be symmetric positive semi-definite")
        object.__setattr__(self, "target", t)
        object.__setattr__(self, "weights", w)

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """Cost at deterministic points z (..., K) (numpy)."""
        d = np.asarray(z, float) - self.target
        return 1.0 - np.exp(-0.5 * np.einsum("...i,ij,...j->...", d, self.weights, d))


def _expected_exp(d: Any, s: Any, w: Any) -> Any:
    """``E[exp(-0.5 (z - z*)^T W (z - z*))] = |I + S W|^-1/2 exp(-0.5 d^T W (I + S W)^-1 d)``."""
    k = d.shape[0]
    a = jnp.eye(k) + s @ w
    wa = jnp.linalg.solve(a.T, w.T).T  # W (I + S W)^-1, symmetric
    _, logdet = jnp.linalg.slogdet(a)
    return jnp.exp(-0.5 * d @ wa @ d - 0.5 * logdet)


def saturating_cost_moments(m: Any, s: Any, target: Any, weights: Any) -> tuple[Any, Any]:
    """Mean and variance of the saturating cost at z ~ N(m, S).

    Args:
        m: (K,), s: (K, K), target: (K,), weights: (K, K).
    Returns:
        (E[c], Var[c]); ``E[c^2]`` uses the same formula with 2W.
    """
    d = m - target
    e1 = _expected_exp(d, s, weights)
    e2 = _expected_exp(d, s, 2.0 * weights)
    return 1.0 - e1, e2 - e1 * e1
