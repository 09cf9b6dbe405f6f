"""glibc's allocator settings that keep memory XLA frees in the process, in one table.

XLA's CPU runtime allocates a program's temporary buffers on every call: hundreds of MB for the
gradient of a long rollout. Allocated from its worker threads, glibc serves them from per-thread
arenas by mmap and unmaps them when freed, so every evaluation faults the same memory in again,
and a training spent a third of its CPU time in the kernel doing so. With one arena, no mmap and
no trim below 2 GiB, a freed buffer is reused by the next call.

This module imports nothing heavy, so that a process can apply the settings (or hand them to a
child's environment) before JAX starts.
"""

from __future__ import annotations

import ctypes
import os
import sys

MALLOC_ENV = "MULLAYA_HIL_KEEP_MEMORY"
"""``off`` or ``0``: leave glibc's allocator as it is."""

#: (mallopt parameter of <malloc.h>, the environment variable glibc reads at start, value)
_SETTINGS = (
    (-8, "MALLOC_ARENA_MAX", 1),  # M_ARENA_MAX: one arena, the main one, grown by brk
    (-4, "MALLOC_MMAP_MAX_", 0),  # M_MMAP_MAX: no allocation by mmap
    (-1, "MALLOC_TRIM_THRESHOLD_", 2**31 - 1),  # M_TRIM_THRESHOLD: keep freed memory up to 2 GiB
)


def _enabled() -> bool:
    return sys.platform.startswith("linux") and os.environ.get(MALLOC_ENV, "").strip().lower() not in ("off", "0")


def keep_freed_memory() -> None:
    """Apply the settings to this process (glibc only). Threads that already have an arena keep
    it, so call this before the threads that allocate start (hil.pilco._jax: before JAX)."""
    if not _enabled():
        return
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):  # not glibc
        return
    for param, _, value in _SETTINGS:
        mallopt(param, value)


def allocator_env() -> dict[str, str]:
    """The same settings as environment variables, for a process that has threads before it
    imports JAX (glibc reads them at its start); empty where they are switched off."""
    return {name: str(value) for _, name, value in _SETTINGS} if _enabled() else {}
