"""A minimal client of the Foxglove WebSocket protocol, for tests: advertise, subscribe, message data."""

from __future__ import annotations

import json
import struct
import time
from dataclasses import dataclass
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
_MESSAGE_DATA = 0x01


@dataclass
class Received:
    """One message as the server sent it: topic, log time (ns) and the decoded JSON payload."""

    topic: str
    log_time_ns: int
    payload: Any


class FoxgloveClient:
    """Connects to ``url``; :meth:`subscribe` to topics once advertised, then :meth:`receive`."""

    def __init__(self, url: str, timeout_s: float = 10.0) -> None:
        self._connection = connect(url, subprotocols=SUBPROTOCOLS, open_timeout=timeout_s)  # type: ignore[arg-type]
        self.ws: ClientConnection = self._connection.__enter__()
        self.channels: dict[str, dict[str, Any]] = {}
        self._subs: dict[int, str] = {}

    def close(self) -> None:
        self._connection.__exit__(None, None, None)

    def _handle_text(self, text: str) -> None:
        msg = json.loads(text)
        if msg.get("op") == "advertise":
            for ch in msg["channels"]:
                self.channels[ch["topic"]] = ch

    def wait_advertised(self, topics: set[str], deadline_s: float) -> None:
        """Read control messages until every topic in ``topics`` is advertised.

        Raises:
            TimeoutError: not all advertised by the deadline.
        """
        end = time.monotonic() + deadline_s
        while not topics <= set(self.channels):
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"not advertised: {sorted(topics - set(self.channels))}")
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                self._handle_text(frame)

    def subscribe(self, topics: list[str]) -> None:
        subs = []
        for i, topic in enumerate(topics, start=len(self._subs) + 1):
            self._subs[i] = topic
            subs.append({"id": i, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def receive(self, timeout_s: float) -> Received | None:
        """The next message on a subscription (None: none within ``timeout_s``).

        Raises:
            ConnectionClosed: the server went away.
        """
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0:
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return None
            if isinstance(frame, str):
                self._handle_text(frame)
                continue
            if frame and frame[0] == _MESSAGE_DATA:
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                return Received(self._subs.get(sub_id, "?"), log_time, json.loads(frame[13:]))
        return None


__all__ = ["ConnectionClosed", "FoxgloveClient", "Received"]
