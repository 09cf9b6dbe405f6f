"""The one place that imports JAX: float64 is switched on here, before any array is made.

Every JAX-using module imports ``jax``/``jnp`` from here, never ``jax`` directly, so that the
order "enable x64, then build arrays" holds however the package is entered.
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402  (must follow the x64 switch)
import jax.scipy.linalg as jsl  # noqa: E402

__all__ = ["jax", "jnp", "jsl"]
