"""SIGTERM and SIGHUP cancel a command's coroutine like Ctrl-C; an inherited SIG_IGN is respected."""

from __future__ import annotations

import asyncio
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from hil.commands.signals import Stopped, run_stoppable


@pytest.fixture(autouse=True)
def _restore_handlers() -> Iterator[None]:
    saved = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


async def _signalled_dive(sig: signal.Signals, cleanup: list[str]) -> str:
    loop = asyncio.get_running_loop()
    loop.call_later(0.05, os.kill, os.getpid(), sig)
    try:
        await asyncio.sleep(5.0)
        return "ran to the end"
    except asyncio.CancelledError:
        cleanup.append("safe state commanded")  # what the episode manager does before re-raising
        raise


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_a_stop_signal_cancels_the_coroutine_and_says_so(sig: signal.Signals) -> None:
    signal.signal(sig, signal.SIG_DFL)
    cleanup: list[str] = []
    with pytest.raises(Stopped) as err:
        run_stoppable(_signalled_dive(sig, cleanup))
    assert cleanup == ["safe state commanded"]
    assert err.value.exit_code == 128 + int(sig)
    assert sig.name in err.value.message and "disarmed" in err.value.message
    assert signal.getsignal(sig) is signal.SIG_DFL, "the handler is removed with the loop"


def test_a_stopped_command_that_is_not_a_dive_says_what_it_left() -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    with pytest.raises(Stopped) as err:
        run_stoppable(_signalled_dive(signal.SIGTERM, []), left="the training was dropped, no policy written")
    assert err.value.message.endswith("as on Ctrl-C: the training was dropped, no policy written")


def test_an_inherited_ignore_stays_ignored() -> None:
    signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup

    async def short() -> str:
        asyncio.get_running_loop().call_later(0.05, os.kill, os.getpid(), signal.SIGHUP)
        await asyncio.sleep(0.2)
        return "ran to the end"

    assert run_stoppable(short()) == "ran to the end"
    assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN


def test_a_coroutine_that_finishes_returns_its_value() -> None:
    async def quick() -> int:
        return 7

    assert run_stoppable(quick()) == 7


def test_a_second_stop_signal_ends_the_process_at_once(tmp_path: Path) -> None:
    """The first SIGTERM waits for a busy worker thread (as a campaign's training); the second does not."""
    script = tmp_path / "busy.py"
    script.write_text(
        "import asyncio, threading, time\n"
        "from hil.commands.signals import run_stoppable\n"
        "async def main():\n"
        "    print('ready', flush=True)\n"
        "    await asyncio.to_thread(time.sleep, 60)\n"
        "run_stoppable(main())\n"
    )
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            preexec_fn=lambda: signal.signal(signal.SIGTERM, signal.SIG_DFL))
    try:
        assert proc.stdout is not None and proc.stdout.readline() == b"ready\n"
        proc.send_signal(signal.SIGTERM)
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=1.0)  # the worker thread holds the first one up
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == -signal.SIGTERM
        assert b"SIGTERM again stops at once" in proc.stderr.read()  # type: ignore[union-attr]
    finally:
        if proc.poll() is None:
            proc.kill()
