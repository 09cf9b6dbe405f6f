"""Every way an episode can end badly ends with the safe state commanded and logged."""

from __future__ import annotations

import asyncio
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from firmware_iface.errors import LinkLost
from firmware_iface.messages import ActuatorCommand
from hil.control.constant import ConstantController
from hil.episode.session import run_dive
from hil.episode.states import Outcome
from hil.logs import read_episode
from hil.navstate import NavState
from hil.safety.config import load_envelope
from sim.plant import Plant
from sim.sil_link import SilLink
from tests.episode.harness import dive


class ExplodingController(ConstantController):
    """Flies straight, then raises at t = 2 s, like a policy with a bug."""

    def __call__(self, t: float, state: NavState) -> ActuatorCommand:
        if t >= 2.0:
            raise ZeroDivisionError("policy bug")
        return super().__call__(t, state)


class WrongTypeController(ConstantController):
    def __call__(self, t: float, state: NavState):  # type: ignore[override]
        return (3000, 0, 0)


def test_controller_crash_aborts_to_safe(tmp_path: Path) -> None:
    d = dive(tmp_path, ExplodingController(ActuatorCommand(2000, 0, 0)))
    assert d.result.outcome is Outcome.ABORTED and d.result.abort.limit == "controller.crash"
    assert "ZeroDivisionError" in d.result.reason
    assert 2.0 <= d.result.abort.t_s < 2.1
    assert d.result.safe_commanded and not d.link.firmware.armed
    names = d.event_names()
    assert names.index("envelope.controller.crash") < names.index("safe.commanded")


def test_controller_returning_garbage_aborts(tmp_path: Path) -> None:
    d = dive(tmp_path, WrongTypeController(ActuatorCommand(0, 0, 0)))
    assert d.result.abort.limit == "controller.crash" and "not an ActuatorCommand" in d.result.reason
    applied = d.log.commands_applied
    assert len(applied["t_s"]) > 0
    assert (applied["propeller_rpm"] == 0.0).all(), "only the (held) safe command ever reached the vehicle"
    assert (applied["elevator_rad"] == load_envelope().safe_elevator_rad).all()


class LosingLink(SilLink):
    """A SIL link whose radio dies at plant time 2 s."""

    async def _send_command(self, command: ActuatorCommand) -> None:
        if self.firmware.time_s >= 2.0:
            self._declare_lost(LinkLost(f"{self.url}: no heartbeat for 3 s"))
            raise LinkLost("lost")
        await super()._send_command(command)


def test_lost_link_aborts_and_logs_that_the_deadman_takes_over(tmp_path: Path) -> None:
    d = dive(tmp_path, command=ActuatorCommand(2500, 0, 0), link_cls=LosingLink)
    assert d.result.outcome is Outcome.ABORTED and d.result.abort.limit == "link.lost"
    names = d.event_names()
    assert "safe.unsent" in names and "safe.commanded" not in names
    # The vehicle's own deadman then stops the propeller: advance the plant and look.
    fw = d.link.firmware
    fw.step(1.0)
    assert fw.status().deadman and fw.plant.propeller.command_rpm == 0.0


def test_cancellation_commands_safe_then_reraises(tmp_path: Path) -> None:
    plant = Plant()
    plant.reset(eta=[0, 0, 2, 0, 0, 0], nu=[1, 0, 0, 0, 0, 0])
    link = SilLink(plant=plant)
    path = tmp_path / "cancel.mcap"

    async def go() -> None:
        task = asyncio.create_task(run_dive(link, ConstantController(ActuatorCommand(1500, 0, 0)), load_envelope(),
                                            rate_hz=10, duration_s=500, log_path=path, metadata={}))
        while plant.time_s < 5.0:
            await asyncio.sleep(0)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    asyncio.run(go())
    assert not link.firmware.armed and plant.propeller.command_rpm == 0.0
    log = read_episode(path)
    names = [e.name for e in log.events]
    assert "episode.cancelled" in names and "safe.commanded" in names and "vehicle.disarmed" in names
    assert log.results["outcome"] == "cancelled"


def _default_stop_signals() -> None:
    # A shell without job control starts background jobs with SIGINT ignored, and children inherit
    # that; the dive under test must see the operator's Ctrl-C whatever started this test run.
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_stop_signal_on_a_real_time_dive_process(tmp_path: Path, sig: signal.Signals) -> None:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil.cli", "dive", "--controller", "constant", "--command", "1500,0,0",
         "--duration", "120", "--realtime", "--log-dir", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, preexec_fn=_default_stop_signals,
    )
    try:
        deadline = time.monotonic() + 30
        while not list(tmp_path.glob("*.mcap")) and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(2.0)  # a couple of seconds of real-time dive
        proc.send_signal(sig)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert b"Traceback" not in out, out.decode()
    if sig == signal.SIGTERM:
        assert proc.returncode == 128 + signal.SIGTERM
        assert b"stopped by SIGTERM" in out, out.decode()
    else:
        assert proc.returncode == 130, out.decode()  # ExitCode.INTERRUPTED
        assert b"interrupted by Ctrl-C" in out, out.decode()
    (path,) = tmp_path.glob("*.mcap")
    log = read_episode(path)
    assert not log.recovered, "closed cleanly, not killed"
    names = [e.name for e in log.events]
    assert "episode.cancelled" in names and "safe.commanded" in names
    assert log.results["outcome"] == "cancelled"
    assert log.commands_applied["propeller_rpm"][-1] == 0.0
    assert 1.0 < log.telemetry_raw["t_s"][-1] < 20.0


def test_preflight_without_telemetry_never_arms(tmp_path: Path) -> None:
    d = dive(tmp_path, faults=("dropout:telemetry",))
    assert d.result.outcome is Outcome.PREFLIGHT_FAILED and "no telemetry" in d.result.reason
    assert not d.link.firmware.armed and d.link.firmware.applied_commands == 0
