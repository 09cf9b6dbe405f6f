"""Run a command's coroutine so that SIGTERM and SIGHUP end it the way Ctrl-C does.

Python's default for SIGTERM and SIGHUP kills the process at once: the episode's log is left for
``hil recover`` and the vehicle stops on its deadman. Cancelling the main task instead lets the
episode manager command the safe state, disarm and close the log, as it does on Ctrl-C (SIGINT,
which ``asyncio.run`` already turns into a cancellation).
"""

from __future__ import annotations

import asyncio
import signal
from collections.abc import Coroutine
from typing import Any, TypeVar

import click

from hil.errors import HilError

T = TypeVar("T")

STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGTERM, signal.SIGHUP)


DIVE_STOPPED = "safe state commanded, disarmed, log closed"
"""What a stopped dive (or campaign) leaves behind."""


class Stopped(HilError):
    """The run was ended by a stop signal, after it ended safe; exits with 128 + signal."""

    def __init__(self, sig: signal.Signals, left: str = DIVE_STOPPED) -> None:
        self.message = f"stopped by {sig.name}, as on Ctrl-C: {left}"
        super().__init__(self.message)
        self.exit_code = 128 + int(sig)


def run_stoppable(main: Coroutine[Any, Any, T], left: str = DIVE_STOPPED) -> T:
    """``asyncio.run(main)``, with SIGTERM and SIGHUP cancelling ``main`` like Ctrl-C.

    ``left``: what a stop leaves behind, for the message (a dive's safe state by default).

    A second stop signal takes its default action (the process ends at once; a dive's log is then
    left for ``hil recover``). A signal that the process inherited as ignored (``nohup`` ignores
    SIGHUP) stays ignored.

    Raises:
        Stopped: a stop signal cancelled ``main``.
        KeyboardInterrupt: Ctrl-C cancelled it (click prints ``Aborted!``).
    """
    received: list[signal.Signals] = []

    async def guarded() -> T:
        loop, task = asyncio.get_running_loop(), asyncio.current_task()
        assert task is not None
        installed = [s for s in STOP_SIGNALS if signal.getsignal(s) is signal.SIG_DFL]

        def stop(sig: signal.Signals) -> None:
            if received:
                # The second one: what the first is waiting for (a training in its worker thread,
                # which no cancellation interrupts) is not worth the operator's wait.
                loop.remove_signal_handler(sig)
                signal.raise_signal(sig)
                return
            received.append(sig)
            click.echo(f"{sig.name}: stopping as on Ctrl-C; {sig.name} again stops at once", err=True)
            task.cancel()

        for sig in installed:
            loop.add_signal_handler(sig, stop, sig)
        try:
            return await main
        finally:
            for sig in installed:
                loop.remove_signal_handler(sig)

    try:
        return asyncio.run(guarded())
    except asyncio.CancelledError:
        if received:
            raise Stopped(received[0], left) from None
        raise
