"""Where an episode log's messages fan out besides its MCAP file (a live viewer).

The writer encodes each message once and hands the same bytes, topic and time to every sink, so
topics and schemas are defined once (:mod:`hil.logs.schemas`, :mod:`hil.logs.scene_schemas`) and a
live view shows exactly what the log holds.
"""

from __future__ import annotations

from typing import Protocol

from hil.logs.schemas import Topic


class MessageSink(Protocol):
    """A consumer of encoded log messages. Both calls run inside the control loop: a sink must
    return at once (queue, drop and count; never wait on a network peer)."""

    def add_topic(self, topic: Topic) -> None:
        """Announce a channel (called for every topic when a log opens; may repeat across dives)."""

    def publish(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """One message of ``topic``: JSON bytes as written to the log, at episode time ``log_time_ns``."""
