"""What importing the library does to the process: freed memory stays for the next evaluation."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from hil.pilco._malloc import MALLOC_ENV

# A worker thread allocates and frees 256 MB twice, as XLA's threads do a program's temporaries on
# every call; the second round's page faults tell whether the first round's memory was kept.
_PROBE = """
import ctypes, resource, threading
import hil.pilco._jax  # noqa: F401

libc = ctypes.CDLL("libc.so.6")
libc.malloc.restype = ctypes.c_void_p
libc.free.argtypes = [ctypes.c_void_p]
size = 256 * 2**20
faults = []
def work():  # malloc, not numpy: numpy asks for huge pages, XLA does not
    for _ in range(2):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        buf = libc.malloc(size)
        ctypes.memset(buf, 1, size)  # touch every page
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
        libc.free(buf)
t = threading.Thread(target=work)
t.start(); t.join()
print(faults[1])
"""

def _second_round_faults(setting: str | None) -> int:
    env = {k: v for k, v in os.environ.items() if k != MALLOC_ENV}
    if setting is not None:
        env[MALLOC_ENV] = setting
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120, check=True)
    return int(out.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator settings")
def test_memory_a_thread_frees_is_reused_not_faulted_in_again() -> None:
    pages = 256 * 2**20 // os.sysconf("SC_PAGE_SIZE")
    kept = _second_round_faults(None)
    returned = _second_round_faults("off")
    assert returned > pages // 2, "without the settings glibc unmaps the buffer and faults it in again"
    assert kept < pages // 20, (kept, returned)
