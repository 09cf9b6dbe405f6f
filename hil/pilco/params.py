"""Constraint transforms: the one mapping between constrained values and unconstrained space.

Positive quantities (lengthscales, variances) are ``floor + exp(raw)``; the floor is where the
noise floor lives, so an optimiser can never step below it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hil.pilco._jax import jnp


@dataclass(frozen=True)
class Positive:
    """``value = floor + exp(raw)``: log-scale (scale-free steps), bounded below by ``floor``."""

    floor: float = 0.0

    def forward(self, raw: jnp.ndarray) -> jnp.ndarray:
        """Unconstrained -> constrained (traced or numpy)."""
        return self.floor + jnp.exp(raw)

    def inverse(self, value: np.ndarray) -> np.ndarray:
        """Constrained -> unconstrained (host side); values at/below the floor map just above it."""
        v = np.asarray(value, dtype=np.float64) - self.floor
        return np.log(np.maximum(v, 1e-12 * max(self.floor, 1.0)))


#: Lengthscales and signal variances: positive, no floor.
POSITIVE = Positive(0.0)
