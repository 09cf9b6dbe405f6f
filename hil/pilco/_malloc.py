"""glibc's allocator settings that keep memory XLA frees in the process, in one table.

XLA's CPU runtime allocates a program's temporary buffers on every call: hundreds of MB for the
gradient of a long rollout. Allocated from its worker threads, glibc serves them from per-thread
arenas by mmap and unmaps them when freed, so every evaluation faults the same memory in again,
and a training spent a third of its CPU time in the kernel doing so. With one arena, no mmap and
no trim below 2 GiB, a freed buffer is reused by the next call.

Where jemalloc is installed, a fresh process had better use it instead (``preload_env``). XLA's
YNNPACK kernels allocate 2-130 KB scratch buffers some 60,000 times a second. Once XLA has compiled
in the process, glibc's single arena holds the compiler's freed memory as many free chunks of
distinct sizes, and every such allocation walks them in the large bins under the arena's lock: a
policy gradient then ran at half the speed of the same program loaded from the persistent cache
(docs/learning.md, "A process that has compiled"). jemalloc's size classes have no such walk.

This module imports nothing heavy, so that a process can apply the settings (or hand them to a
child's environment) before JAX starts.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

MALLOC_ENV = "MULLAYA_HIL_KEEP_MEMORY"
"""``off`` or ``0``: leave glibc's allocator as it is (and jemalloc's page purging)."""

ALLOCATOR_ENV = "MULLAYA_HIL_ALLOCATOR"
"""``glibc``: never preload jemalloc; a path or soname: preload that library; unset or ``auto``:
jemalloc if the system has it (``libjemalloc.so.2``, Debian's ``libjemalloc2``)."""

_PRELOADED_ENV = "MULLAYA_HIL_PRELOADED"  # set in the process started with it: never twice

#: jemalloc keeps freed pages (no decay), as the glibc settings below keep freed memory
_JEMALLOC_CONF = "dirty_decay_ms:-1,muzzy_decay_ms:-1"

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


def _jemalloc() -> str | None:
    choice = os.environ.get(ALLOCATOR_ENV, "auto").strip()
    if not sys.platform.startswith("linux") or choice.lower() in ("glibc", "off", "0"):
        return None
    if choice.lower() not in ("", "auto"):
        return choice
    return ctypes.util.find_library("jemalloc")


def preload_env() -> dict[str, str]:
    """What to add to a fresh process's environment so that it runs on jemalloc: ``LD_PRELOAD``
    (and ``MALLOC_CONF`` unless freed memory may be returned); empty where jemalloc is not
    installed, is switched off (``$MULLAYA_HIL_ALLOCATOR=glibc``), or is preloaded already."""
    preloaded = os.environ.get("LD_PRELOAD", "")
    if os.environ.get(_PRELOADED_ENV) or "jemalloc" in preloaded:  # before the library search
        return {}
    lib = _jemalloc()
    if lib is None:
        return {}
    env = {"LD_PRELOAD": f"{lib} {preloaded}".strip(), _PRELOADED_ENV: lib}
    if _enabled() and "MALLOC_CONF" not in os.environ:
        env["MALLOC_CONF"] = _JEMALLOC_CONF
    return env
