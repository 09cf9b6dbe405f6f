"""The live view: a Foxglove WebSocket server (``foxglove-sdk``) fed by the episode log's messages.

:class:`LiveServer` is a :class:`hil.logs.sink.MessageSink`: the log writer hands it each message
as written, on the same topics and schemas. ``publish`` only puts the bytes on a bounded queue and
returns; a publisher thread hands them to the SDK, whose per-client backlog drops the oldest
messages of a slow client instead of waiting for it. When the queue itself is full (the publisher
cannot keep up), the message is dropped and counted (:attr:`LiveStats.dropped`): the control loop
never waits for a viewer.

Latched topics (the scene, the static frame) are written once per dive; the server sends the last
one again when a client subscribes and every few seconds, so a viewer that connects mid-dive
still sees the course.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass
from typing import Any

from hil.foxglove.address import ServerAddress
from hil.foxglove.errors import FoxgloveServerError
from hil.logs.schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, Topic
from hil.logs.scene_schemas import LATCHED_TOPICS

_log = logging.getLogger(__name__)

DEFAULT_QUEUE = 4096
"""Messages held between the control loop and the publisher thread (a few seconds of a dive)."""
DEFAULT_BACKLOG = 1024
"""Messages the SDK holds per client before it drops that client's oldest."""
_RELATCH_S = 2.0  # wall-clock period of re-sending the latched messages
_STOP = object()


@dataclass
class LiveStats:
    """What the live server did: messages handed to the SDK, dropped on a full queue, and
    SDK calls that failed."""

    published: int = 0
    dropped: int = 0
    errors: int = 0


class LiveServer:
    """A Foxglove WebSocket server on ``address``, started at once; ``close()`` stops it (safe twice).

    Args:
        address: where to bind (port 0: a free one; :attr:`port` tells which).
        queue_size: messages held for the publisher thread.
        backlog: messages the SDK holds per client.

    Raises:
        FoxgloveServerError: the server cannot bind.
    """

    def __init__(self, address: ServerAddress, *, queue_size: int = DEFAULT_QUEUE, backlog: int = DEFAULT_BACKLOG) -> None:
        import foxglove  # the SDK is loaded only when a live view is asked for

        self._fg = foxglove
        self.address = address
        self.stats = LiveStats()
        self._context = foxglove.Context()  # our own: channels of another server never leak into this one
        self._channels: dict[str, Any] = {}
        self._latched: dict[str, bytes] = {}
        self._last_ns = 0
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_size)
        self._lock = threading.Lock()
        self._closed = False
        try:
            self._server = foxglove.start_server(
                name="mullaya-hil", host=address.host, port=address.port, context=self._context,
                server_listener=_Listener(self), message_backlog_size=backlog,
            )  # fmt: skip
        except Exception as exc:  # the SDK raises its own error type for a taken port or a bad host
            raise FoxgloveServerError(f"cannot serve Foxglove on {address.host}:{address.port}: {exc}") from exc
        self._thread = threading.Thread(target=self._run, name="foxglove-live", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return int(self._server.port)

    @property
    def url(self) -> str:
        """``ws://HOST:PORT`` for Foxglove's "Open connection"."""
        host = f"[{self.address.host}]" if ":" in self.address.host else self.address.host
        return f"ws://{host}:{self.port}"

    # ----- MessageSink -------------------------------------------------------------------------------
    def add_topic(self, topic: Topic) -> None:
        """Advertise ``topic`` (once; later dives reuse the channel)."""
        with self._lock:
            if topic.name in self._channels or self._closed:
                return
            schema = self._fg.Schema(name=topic.schema_name, encoding=SCHEMA_ENCODING, data=topic.schema_bytes())
            self._channels[topic.name] = self._fg.Channel(topic.name, schema=schema, message_encoding=MESSAGE_ENCODING,
                                                          context=self._context)

    def publish(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Queue one message; drops and counts it when the queue is full. Never blocks."""
        if topic in LATCHED_TOPICS:
            self._latched[topic] = data
        try:
            self._queue.put_nowait((topic, log_time_ns, data))
        except queue.Full:
            self.stats.dropped += 1

    # ----- lifecycle ---------------------------------------------------------------------------------
    def close(self) -> None:
        """Send what is queued, stop the publisher thread and the server."""
        if self._closed:
            return
        self._closed = True
        try:
            self._queue.put(_STOP, timeout=1.0)
        except queue.Full:
            pass
        self._thread.join(5.0)
        self._server.stop()

    def __enter__(self) -> "LiveServer":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def relatch(self) -> None:
        """Send the latched messages again (a client subscribed)."""
        for topic, data in list(self._latched.items()):
            try:
                self._queue.put_nowait((topic, None, data))
            except queue.Full:
                self.stats.dropped += 1

    # ----- publisher thread --------------------------------------------------------------------------
    def _run(self) -> None:
        next_relatch = time.monotonic() + _RELATCH_S
        while True:
            try:
                item = self._queue.get(timeout=_RELATCH_S)
            except queue.Empty:
                item = None
            if item is _STOP:
                return
            if item is not None:
                self._send(*item)
            if time.monotonic() >= next_relatch:
                next_relatch = time.monotonic() + _RELATCH_S
                for topic, data in list(self._latched.items()):
                    self._send(topic, None, data)

    def _send(self, topic: str, log_time_ns: int | None, data: bytes) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            return
        # A re-sent latched message carries the newest time, so a live timeline never runs backwards.
        ns = self._last_ns if log_time_ns is None else log_time_ns
        self._last_ns = max(self._last_ns, ns)
        try:
            channel.log(data, log_time=ns)
            self.stats.published += 1
        except Exception:  # a viewer problem must not end the dive: count it and carry on
            self.stats.errors += 1
            _log.debug("foxglove: cannot log on %s", topic, exc_info=True)


class _Listener:
    """The SDK's server callbacks: a new subscriber to a latched topic gets its last message."""

    def __init__(self, server: LiveServer) -> None:
        self._server = server

    def on_subscribe(self, client: Any, channel: Any) -> None:
        if channel.topic in LATCHED_TOPICS:
            self._server.relatch()

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        """Nothing to do."""
