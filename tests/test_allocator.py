"""The ``hil`` console script runs on jemalloc where the system has it: it executes itself once
more with the library preloaded, never twice, and not when told to stay on glibc."""

from __future__ import annotations

import ctypes.util
import os
import subprocess
import sys
from importlib.metadata import version
from pathlib import Path

import pytest

from hil.pilco import _malloc
from hil.pilco._malloc import ALLOCATOR_ENV, MALLOC_ENV, preload_env

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="LD_PRELOAD is the Linux loader's")

_CLEAN = (ALLOCATOR_ENV, MALLOC_ENV, "LD_PRELOAD", "MALLOC_CONF", _malloc._PRELOADED_ENV)

# Each start of the script prints one line (is a jemalloc mapped?) before the console entry runs.
_PROBE = """
print("jemalloc" in open("/proc/self/maps").read(), flush=True)
from hil.cli import entry
entry()
"""


def _base_env() -> dict[str, str]:
    """This process's environment without the allocator's variables."""
    return {k: v for k, v in os.environ.items() if k not in _CLEAN}


@pytest.fixture
def clean_env(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    for name in _CLEAN:
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


def test_glibc_choice_preloads_nothing(clean_env: pytest.MonkeyPatch) -> None:
    clean_env.setenv(ALLOCATOR_ENV, "glibc")
    assert preload_env() == {}


def test_a_named_library_is_preloaded_before_the_others_with_its_pages_kept(clean_env: pytest.MonkeyPatch) -> None:
    clean_env.setenv(ALLOCATOR_ENV, "/opt/lib/libjemalloc.so.2")
    clean_env.setenv("LD_PRELOAD", "libother.so")
    env = preload_env()
    assert env["LD_PRELOAD"] == "/opt/lib/libjemalloc.so.2 libother.so"
    assert env["MALLOC_CONF"] == "dirty_decay_ms:-1,muzzy_decay_ms:-1"
    clean_env.setenv(MALLOC_ENV, "off")  # freed memory may go back: jemalloc's own purging
    assert "MALLOC_CONF" not in preload_env()


def test_a_process_started_with_it_does_not_ask_again(clean_env: pytest.MonkeyPatch) -> None:
    clean_env.setenv(ALLOCATOR_ENV, "/opt/lib/libjemalloc.so.2")
    clean_env.setenv("LD_PRELOAD", "/opt/lib/libjemalloc.so.2")
    assert preload_env() == {}
    clean_env.setenv("LD_PRELOAD", "")
    clean_env.setenv(_malloc._PRELOADED_ENV, "/opt/lib/libtcmalloc.so")  # any name: the marker decides
    assert preload_env() == {}


def _starts(tmp_path: Path, **env: str) -> list[str]:
    script = tmp_path / "hil-probe.py"
    script.write_text(_PROBE)
    out = subprocess.run([sys.executable, str(script), "--version"], env=_base_env() | env, capture_output=True,
                         text=True, timeout=60, check=True)
    lines = out.stdout.strip().splitlines()
    assert lines[-1].endswith("version " + version("mullaya-hil")), out.stdout
    return lines[:-1]


def test_the_entry_executes_itself_once_and_then_runs_the_command(tmp_path: Path) -> None:
    # a library the loader cannot find: it warns and goes on, and the marker stops a second start
    assert _starts(tmp_path, **{ALLOCATOR_ENV: str(tmp_path / "libnothing.so")}) == ["False", "False"]
    assert _starts(tmp_path, **{ALLOCATOR_ENV: "glibc"}) == ["False"]


def test_started_as_a_module_it_executes_itself_once_as_that_module(tmp_path: Path) -> None:
    # `python -m hil.cli` (the benchmarks' sweeps): the loader names a missing preload once per
    # start that asks for it, so one complaint is one re-execution, and the command still runs
    missing = str(tmp_path / "libnothing.so")
    for choice, complaints in ((missing, 1), ("glibc", 0)):
        out = subprocess.run([sys.executable, "-m", "hil.cli", "--version"], env=_base_env() | {ALLOCATOR_ENV: choice},
                             capture_output=True, text=True, timeout=60, check=True)
        assert out.stdout.strip().endswith("version " + version("mullaya-hil")), out.stdout
        assert out.stderr.count("libnothing.so") == complaints, out.stderr


@pytest.mark.skipif(ctypes.util.find_library("jemalloc") is None, reason="jemalloc is not installed")
def test_with_jemalloc_installed_the_command_runs_on_it(tmp_path: Path) -> None:
    assert _starts(tmp_path) == ["False", "True"]
