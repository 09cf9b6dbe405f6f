"""A real-time SIL dive served live: a Foxglove protocol client subscribes to /pose and the poses it
decodes are the log's."""

from __future__ import annotations

import json
import queue
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from hil.logs.scene_schemas import ALL_TOPICS

pytest.importorskip("foxglove")
pytest.importorskip("websockets")
from .ws_client import ConnectionClosed, FoxgloveClient  # noqa: E402

_DEADLINE_S = 120.0


def _lines(stream, out: queue.Queue) -> None:
    for line in iter(stream.readline, ""):
        out.put(line)
    out.put(None)


def _log_poses(path: Path) -> dict[int, float]:
    with path.open("rb") as f:
        return {m.log_time: json.loads(m.data)["pose"]["position"]["z"]
                for _, _, m in make_reader(f).iter_messages(topics=["/pose"])}


def test_live_poses_match_the_log(tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "hil.cli", "dive", "--scenario", "depth", "--realtime", "--duration", "8",
         "--foxglove", "127.0.0.1:0", "--log-dir", str(tmp_path)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    err: queue.Queue = queue.Queue()
    threading.Thread(target=_lines, args=(proc.stderr, err), daemon=True).start()
    received = []
    try:
        end = time.monotonic() + _DEADLINE_S
        url = None
        while url is None and time.monotonic() < end:
            try:
                line = err.get(timeout=1.0)
            except queue.Empty:
                continue
            assert line is not None, "hil dive ended before it served Foxglove"
            if m := re.search(r"foxglove: serving (ws://127\.0\.0\.1:\d+)", line):
                url = m.group(1)
        assert url is not None, "hil dive never said where it serves Foxglove"
        client = FoxgloveClient(url)
        try:
            client.wait_advertised({t.name for t in ALL_TOPICS}, deadline_s=30.0)
            for topic in ALL_TOPICS:  # the log's channels and schemas, byte for byte
                channel = client.channels[topic.name]
                assert (channel["schemaName"], channel["encoding"]) == (topic.schema_name, "json")
                assert channel["schema"] == topic.schema_bytes().decode()
            client.subscribe(["/pose"])
            scenes = []
            while time.monotonic() < end:
                try:
                    msg = client.receive(timeout_s=1.0)
                except ConnectionClosed:
                    break  # the dive ended and the server stopped
                if msg is None:
                    if proc.poll() is not None:
                        break
                elif msg.topic == "/scene":
                    scenes.append(msg.payload)
                else:
                    received.append(msg)
                    if len(received) == 5:
                        client.subscribe(["/scene"])  # long after the scene was written at t = 0
        finally:
            client.close()
        out, _ = proc.communicate(timeout=max(1.0, end - time.monotonic()))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, out
    # A late subscriber still gets the course (latched), the depth scenario's targets among it.
    assert scenes, "the scene was not sent to a client that subscribed mid-dive"
    assert "course/targets" in {e["id"] for e in scenes[0]["entities"]}
    log_path = Path(re.search(r"log: (\S+\.mcap)", out).group(1))
    logged = _log_poses(log_path)
    assert len(received) >= 10, f"only {len(received)} poses arrived live"
    assert all(msg.topic == "/pose" for msg in received)
    for msg in received:
        assert msg.log_time_ns in logged, "a live pose the log does not have"
        assert msg.payload["pose"]["position"]["z"] == pytest.approx(logged[msg.log_time_ns], abs=1e-9)
    # The dive dives: the poses that arrived span some depth, so matching them is not trivial.
    depths = [msg.payload["pose"]["position"]["z"] for msg in received]
    assert max(depths) - min(depths) > 0.05
