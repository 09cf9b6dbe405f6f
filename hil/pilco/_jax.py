"""The one place that imports JAX: float64 and the persistent compilation cache are switched on here.

Every JAX-using module imports ``jax``/``jnp`` from here, never ``jax`` directly, so that the
order "enable x64, then build arrays" holds however the package is entered.

The compiled rollouts are cached on disk (``$MULLAYA_HIL_JAX_CACHE``, default
``$XDG_CACHE_HOME/mullaya-hil/jax`` or ``~/.cache/mullaya-hil/jax``; an empty value or ``off``
disables it), so a fresh process with the same shapes loads the programs instead of compiling them.
"""

from __future__ import annotations

import os
from pathlib import Path

from hil.pilco._malloc import MALLOC_ENV, keep_freed_memory

keep_freed_memory()  # before JAX: XLA's threads take their arenas when they start

import jax  # noqa: E402  (after the allocator settings)

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402  (must follow the x64 switch)
import jax.scipy.linalg as jsl  # noqa: E402

CACHE_ENV = "MULLAYA_HIL_JAX_CACHE"


def compilation_cache_dir() -> Path | None:
    """Where compiled programs are kept (None: the cache is switched off by ``$MULLAYA_HIL_JAX_CACHE``)."""
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in ("", "off", "0", "none") else Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "mullaya-hil" / "jax"


def _enable_cache() -> None:
    path = compilation_cache_dir()
    if path is None or jax.config.jax_compilation_cache_dir:  # off, or the caller set one already
        return
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:  # a read-only home: compile every time rather than fail
        return
    jax.config.update("jax_compilation_cache_dir", str(path))
    # every program, however quick to compile: the point is that a fresh process compiles nothing
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


_enable_cache()

__all__ = ["CACHE_ENV", "MALLOC_ENV", "compilation_cache_dir", "jax", "jnp", "jsl"]
