"""``hil sil`` in its own process: the bridge and a stock ground station (MAVProxy) see a submarine."""

from __future__ import annotations

import importlib.util
import math
import os
import re
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

import pytest

from firmware_iface import LinkTimeout, open_link
from tests.links.conftest import run

SIL = [sys.executable, "-c", "from hil.commands.sil import sil_command; sil_command()"]


def _read_line(proc: subprocess.Popen[str], pattern: str, timeout: float) -> re.Match[str]:
    """The first stderr line of ``proc`` matching ``pattern``, within ``timeout`` s."""
    assert proc.stderr is not None
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stderr], [], [], max(0.0, deadline - time.monotonic()))
        if not ready:
            break
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line)
        if match := re.search(pattern, line):
            return match
    raise AssertionError(f"no line matching {pattern!r} within {timeout} s; got {seen!r}")


def _stop(proc: subprocess.Popen[str]) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.wait(timeout=5.0)


def _start_sil(*args: str) -> tuple[subprocess.Popen[str], int]:
    proc = subprocess.Popen(SIL + ["--mavlink", "udpin:127.0.0.1:0", *args], stderr=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, stdin=subprocess.DEVNULL, text=True)
    try:
        port = int(_read_line(proc, r"\(port (\d+)\)", 20.0).group(1))
    except BaseException:
        _stop(proc)
        raise
    return proc, port


def test_sil_process_serves_the_bridge_with_faults_from_the_command_line() -> None:
    """NaN depth and delayed telemetry switched on from the command line reach the bridge."""
    proc, port = _start_sil("--speed", "4", "--fault", "nan:depth@0", "--fault", "delay:telemetry=0.5@0",
                            "--depth", "2")
    try:
        async def body() -> None:
            async with open_link(f"mavlink:udpout:127.0.0.1:{port}") as link:
                tel = await link.next_telemetry(3.0)
                assert tel.depth_m is not None and math.isnan(tel.depth_m)
                assert tel.pitch_rad is not None and math.isfinite(tel.pitch_rad)
                await link.arm(timeout=3.0)
                assert link.status is not None and link.status.armed
                assert "nan:depth" in link.status.faults and "delay:telemetry" in link.status.faults
                # Delayed telemetry keeps its own stamps: it trails the vehicle's clock by 0.5 s.
                tel = await link.next_telemetry(2.0)
                assert link.status.time_s - tel.time_s > 0.3

        run(body(), timeout=15.0)
    finally:
        assert _stop(proc) == 0


def test_telemetry_dropout_from_the_command_line() -> None:
    proc, port = _start_sil("--speed", "4", "--fault", "dropout:telemetry@0")
    try:
        async def body() -> None:
            async with open_link(f"mavlink:udpout:127.0.0.1:{port}") as link:  # heartbeats still come
                with pytest.raises(LinkTimeout):
                    await link.next_telemetry(0.6)
                assert link.health().connected

        run(body(), timeout=15.0)
    finally:
        _stop(proc)


@pytest.fixture(scope="session")
def mavproxy() -> Iterator[list[str]]:
    """The MAVProxy command, installing MAVProxy from PyPI if needed (skips if that fails)."""
    if importlib.util.find_spec("MAVProxy") is None:
        try:
            subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "MAVProxy"], check=True,
                           timeout=240, capture_output=True)
        except (subprocess.SubprocessError, OSError) as exc:
            pytest.skip(f"MAVProxy could not be installed: {exc}")
        importlib.invalidate_caches()
        if importlib.util.find_spec("MAVProxy") is None:
            pytest.skip("MAVProxy installed but not importable")
    yield [sys.executable, "-m", "MAVProxy.mavproxy"]


class _Output:
    """A process's merged output, read by a thread as it comes, for waits on what it has printed."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        self._chunks: list[str] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._read, args=(proc.stdout,), daemon=True)
        self._thread.start()

    def _read(self, stream: IO[str]) -> None:
        for line in stream:
            with self._lock:
                self._chunks.append(line)

    @property
    def text(self) -> str:
        with self._lock:
            return "".join(self._chunks)

    def wait_for(self, ready: Callable[[str], bool], timeout: float, what: str) -> None:
        """Until ``ready(text)``, at most ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while not ready(self.text):
            if time.monotonic() > deadline:
                raise AssertionError(f"no {what} within {timeout} s: {self.text[-2000:]}")
            time.sleep(0.05)


def _armed_on_deadman(text: str) -> bool:
    """The last heartbeat says armed, and critical: with no set-points the vehicle's deadman holds."""
    beats = re.findall(r"HEARTBEAT \{type : 12, .*base_mode : (\d+), custom_mode : 0, system_status : (\d+)", text)
    return bool(beats) and int(beats[-1][0]) & 128 != 0 and int(beats[-1][1]) == 5


def test_stock_ground_station_sees_a_submarine(mavproxy: list[str], tmp_path: Path) -> None:
    proc, port = _start_sil("--depth", "3")
    gcs = subprocess.Popen(
        mavproxy + [f"--master=udpout:127.0.0.1:{port}", "--source-system=255", "--nowait"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
        env={**os.environ, "HOME": str(tmp_path)},
    )
    output = _Output(gcs)
    try:
        assert gcs.stdin is not None
        output.wait_for(lambda t: "Detected vehicle 1:1" in t, 60.0, "vehicle detected")
        gcs.stdin.write("status HEARTBEAT\narm throttle\n")
        gcs.stdin.flush()
        deadline = time.monotonic() + 20.0
        while not ("ATTITUDE {" in output.text and "SCALED_PRESSURE {" in output.text) and time.monotonic() < deadline:
            gcs.stdin.write("status ATTITUDE\nstatus SCALED_PRESSURE\n")  # each prints only a message already received
            gcs.stdin.flush()
            time.sleep(0.5)
        output.wait_for(lambda t: "COMPONENT_ARM_DISARM: ACCEPTED" in t and "SCALED_PRESSURE {" in t, 20.0, "arm answer")
        deadline = time.monotonic() + 20.0
        while not _armed_on_deadman(output.text) and time.monotonic() < deadline:
            gcs.stdin.write("status HEARTBEAT\n")  # until a heartbeat says so
            gcs.stdin.flush()
            time.sleep(0.5)
        gcs.stdin.write("exit\n")
        gcs.stdin.flush()
        try:
            gcs.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            gcs.kill()
            gcs.wait(timeout=5.0)
    finally:
        if gcs.poll() is None:
            gcs.kill()
        _stop(proc)
    output._thread.join(timeout=5.0)
    out = output.text
    assert "Detected vehicle 1:1" in out, out[-2000:]
    beats = re.findall(r"HEARTBEAT \{type : (\d+), autopilot : \d+, base_mode : (\d+)", out)
    assert beats and all(int(t) == 12 for t, _ in beats), out[-2000:]  # MAV_TYPE_SUBMARINE
    assert "COMPONENT_ARM_DISARM: ACCEPTED" in out and "ARMED" in out, "a stock GCS arms it with COMMAND_LONG"
    heartbeat = r"HEARTBEAT \{type : 12, .*base_mode : (\d+), custom_mode : 0, system_status : (\d+)"
    base_mode, status = re.findall(heartbeat, out)[-1]
    assert int(base_mode) & 128  # MAV_MODE_FLAG_SAFETY_ARMED
    assert int(status) == 5  # MAV_STATE_CRITICAL: the GCS sends no set-points, so the deadman holds
    attitude = re.search(r"ATTITUDE \{time_boot_ms : \d+, roll : (\S+), pitch : (\S+),", out)
    assert attitude and math.isfinite(float(attitude.group(2).rstrip(",")))
    pressure = re.search(r"SCALED_PRESSURE \{time_boot_ms : \d+, press_abs : (\S+), press_diff : (\S+),", out)
    assert pressure and float(pressure.group(2).rstrip(",")) > 50.0  # about 100 hPa per metre of depth


def test_preflight_over_mavlink_against_hil_sil_in_its_own_process() -> None:
    from click.testing import CliRunner

    from hil.cli import main

    proc, port = _start_sil()
    try:
        result = CliRunner().invoke(main, ["preflight", "--link", f"mavlink:udpout:127.0.0.1:{port}"])
        assert result.exit_code == 0, result.output
        assert result.output.count("PASS") == 8 and "FAIL" not in result.output
    finally:
        assert _stop(proc) == 0
