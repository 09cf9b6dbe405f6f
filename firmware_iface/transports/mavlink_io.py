"""A pymavlink connection on the asyncio loop: one reader callback, one writer task.

pymavlink is neither asyncio-native nor thread-safe (the MAVLink object holds the sequence
number and the signing timestamp), so everything touching it runs on the loop thread: the fd is
watched with ``loop.add_reader`` and drained on each wake-up, and every send goes through one
queue served by one writer task, which packs what is queued into as few datagrams as possible.
Both the bridge link and the vehicle server use this class.
"""

from __future__ import annotations

import asyncio
import errno
import hashlib
import hmac
import logging
import re
from collections.abc import Callable
from typing import Any, TypeAlias

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from firmware_iface.errors import LinkConfigError, LinkError
from firmware_iface.transports.mavlink_peers import Address, PeerTable

log = logging.getLogger(__name__)

Message: TypeAlias = mavlink2.MAVLink_message

_MAX_DATAGRAMS_PER_WAKE = 256
"""Bound on the work done per reader wake-up, so a flood cannot starve the loop."""
_RECV_BYTES = 65535
_QUEUE_SIZE = 4096
_MAX_BATCH = 64
_MAX_DATAGRAM = 1400
"""Bytes per write at most, so a batch stays within one Ethernet frame on a real network."""


DEVICE_FORMS = ("udpin:HOST:PORT", "udpout:HOST:PORT", "udp:HOST:PORT", "tcp:HOST:PORT", "tcpin:HOST:PORT",
                "/dev/SERIAL[,BAUD]", "COMn[,BAUD]")
"""The pymavlink connection strings a link or vehicle accepts."""

_NET_DEVICE = re.compile(r"^(udpin|udpout|udp|tcp|tcpin):(?P<host>[^:\s]*):(?P<port>[0-9]{1,5})$")
_SERIAL_DEVICE = re.compile(r"^(/dev/[^\s,]+|COM[0-9]+)(,(?P<baud>[0-9]+))?$", re.IGNORECASE)


def check_device(device: str) -> str:
    """``device`` if it is a connection string of one of :data:`DEVICE_FORMS`.

    pymavlink treats any string it does not recognise as a serial port name (and fails with an
    unrelated error, or opens a file), so the forms are checked here first.

    Raises:
        LinkConfigError: any other string.
    """
    net = _NET_DEVICE.match(device) if isinstance(device, str) else None
    if net is not None and net["host"] and int(net["port"]) <= 65535:
        return device
    if isinstance(device, str) and _SERIAL_DEVICE.match(device):
        return device
    raise LinkConfigError(
        f"bad MAVLink connection string {device!r}; expected one of {', '.join(DEVICE_FORMS)}")


def signing_key(key: bytes | str) -> bytes:
    """A 32-byte MAVLink 2 secret: raw bytes as given, or SHA-256 of a passphrase (MAVProxy's rule).

    Raises:
        LinkConfigError: bytes that are not 32 long, or an empty passphrase.
    """
    if isinstance(key, str):
        if not key:
            raise LinkConfigError("empty MAVLink signing passphrase")
        return hashlib.sha256(key.encode()).digest()
    if len(key) != 32:
        raise LinkConfigError(f"a MAVLink signing key is 32 bytes, got {len(key)}")
    return bytes(key)


class _VerifyingMAVLink(mavlink2.MAVLink):
    """pymavlink's MAVLink 2 parser with the signature verified before the stream's timestamp moves.

    pymavlink's own ``check_signature`` stores a packet's timestamp for its (link, system,
    component) stream before it compares the signature, so one forged packet with a future
    timestamp makes every later, correctly signed packet of that stream look like a replay.
    Here a packet moves the stream's timestamp (and ours) only once its signature is good; the
    replay rules are pymavlink's (newer than the stream's last; a new stream at most a minute old).
    """

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        signing = self.signing
        assert signing.secret_key is not None
        digest = hashlib.sha256(signing.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            return False
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = tlow + (thigh << 32)
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = signing.stream_timestamps.get(stream)
        if last is not None and timestamp <= last:
            return False  # a replay, or reordered
        if last is None and timestamp + _NEW_STREAM_SLACK < signing.timestamp:
            return False  # a new stream far in the past: a replay of an old session
        signing.stream_timestamps[stream] = timestamp
        signing.timestamp = max(signing.timestamp, timestamp)
        return True


_NEW_STREAM_SLACK = 6000 * 1000
"""How far behind our own signing timestamp a new stream may start, 10 us units (one minute,
pymavlink's rule)."""


class MavEndpoint:
    """One pymavlink connection, MAVLink 2 only, optionally signing and enforcing signatures.

    Args:
        device: pymavlink connection string, e.g. ``udpin:127.0.0.1:0`` or ``udpout:127.0.0.1:14550``.
        source_system, source_component: our ids in every message we send.
        key: MAVLink 2 signing secret (32 bytes) or None. When set, outgoing messages are signed
            and incoming unsigned or wrongly signed ones are dropped (reported to ``on_bad``).
        link_id: signing link id (0..255).
        on_message: called on the loop thread with each accepted message.
        on_bad: called with a reason for each datagram part that failed to parse or verify.

    Raises:
        LinkConfigError: ``device`` is not one of :data:`DEVICE_FORMS`.
    """

    def __init__(self, device: str, *, source_system: int, source_component: int,
                 on_message: Callable[[Message], None], on_bad: Callable[[str], None],
                 key: bytes | None = None, link_id: int = 0) -> None:
        self.device = check_device(device)
        self.source_system = source_system
        self.source_component = source_component
        self.key = key
        self.link_id = link_id
        self._on_message = on_message
        self._on_bad = on_bad
        self._conn: Any = None
        self._fd: int | None = None
        self._queue: asyncio.Queue[Message] = asyncio.Queue(maxsize=_QUEUE_SIZE)
        self._writer: asyncio.Task[None] | None = None
        self.sent = 0
        self.send_dropped = 0
        self.error: BaseException | None = None
        self._datagrams = False
        self.peers: PeerTable | None = None
        """For a listening UDP connection (``udpin``, ``udp``), the addresses we answer; else None."""

    @property
    def local_port(self) -> int | None:
        """The UDP port we are bound to (useful with ``udpin:127.0.0.1:0``), else None."""
        port = getattr(self._conn, "port", None)
        if port is None or not hasattr(port, "getsockname"):
            return None
        return int(port.getsockname()[1])

    async def open(self) -> None:
        """Open the connection and start reading and writing.

        Raises:
            LinkConfigError: the connection string is malformed.
            LinkError: the device could not be opened.
        """
        loop = asyncio.get_running_loop()
        try:
            # mavutil may block (TCP connect, serial open): keep that off the loop thread.
            conn = await asyncio.to_thread(
                mavutil.mavlink_connection, self.device,
                source_system=self.source_system, source_component=self.source_component,
            )
        except (ValueError, IndexError) as exc:
            raise LinkConfigError(f"bad MAVLink connection string {self.device!r}: {exc}") from exc
        except OSError as exc:
            raise LinkError(f"cannot open MAVLink connection {self.device!r}: {exc}") from exc
        # mavutil picks its dialect from the MAVLINK20 environment variable and may switch the
        # global dialect on the first v2 byte; we pin our own MAVLink 2 parser instead.
        conn.mav = _VerifyingMAVLink(conn, srcSystem=self.source_system, srcComponent=self.source_component)
        conn.mav.robust_parsing = True
        conn.first_byte = False
        conn.WIRE_PROTOCOL_VERSION = "2.0"
        if self.key is not None:
            conn.setup_signing(self.key, sign_outgoing=True, allow_unsigned_callback=None, link_id=self.link_id)
        self._conn = conn
        self._fd = conn.fd if isinstance(conn.fd, int) else conn.port.fileno()
        self._datagrams = isinstance(conn, (mavutil.mavudp, mavutil.mavmcast))
        if isinstance(conn, mavutil.mavudp) and conn.udp_server:
            # We do the listening socket's sendto/recvfrom ourselves: see mavlink_peers.
            self.peers = PeerTable()
        loop.add_reader(self._fd, self._on_readable)
        self._writer = asyncio.create_task(self._write_loop(), name=f"mavlink-writer {self.device}")

    def send(self, msg: Message) -> None:
        """Queue ``msg`` for the writer task (drops and counts it when the queue is full)."""
        if self._writer is None:
            raise LinkError(f"MAVLink connection {self.device!r} is not open")
        if self.error is not None:
            raise LinkError(f"MAVLink connection {self.device!r} failed: {self.error}") from self.error
        try:
            self._queue.put_nowait(msg)
        except asyncio.QueueFull:
            self.send_dropped += 1

    async def close(self) -> None:
        """Stop reading, flush what is queued (bounded), close; safe to call twice."""
        if self._fd is not None:
            asyncio.get_running_loop().remove_reader(self._fd)
            self._fd = None
        writer, self._writer = self._writer, None
        if writer is not None:
            try:
                await asyncio.wait_for(self._queue.join(), 0.2)
            except TimeoutError:
                pass  # a peer that is gone does not get to hold up close()
            finally:
                writer.cancel()
                await asyncio.wait({writer})
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    async def _write_loop(self) -> None:
        conn = self._conn
        while True:
            batch = [await self._queue.get()]
            while len(batch) < _MAX_BATCH and not self._queue.empty():
                batch.append(self._queue.get_nowait())
            try:
                # One write per batch: a telemetry burst is one datagram, not six sendto() calls
                # (each of which costs a trip through the kernel's loopback path).
                for chunk in _pack(conn.mav, batch):
                    if self.peers is None:
                        conn.write(chunk)
                    else:
                        self._send_to_peers(conn.port, chunk)
                self.sent += len(batch)
            except OSError as exc:
                # UDP send errors are swallowed inside pymavlink; this is TCP or serial failing.
                self.error = exc
                log.warning("MAVLink write on %s failed: %s", self.device, exc)
            finally:
                for _ in batch:
                    self._queue.task_done()

    def _send_to_peers(self, sock: Any, chunk: bytes) -> None:
        assert self.peers is not None
        for address in self.peers.live():
            try:
                sock.sendto(chunk, address)
            except OSError:
                pass  # as pymavlink's own UDP write: a peer gone away must not stop the others

    def _receive(self, conn: Any) -> tuple[bytes, Address | None]:
        if self.peers is None:
            return conn.recv(_RECV_BYTES), None
        try:
            data, address = conn.port.recvfrom(_RECV_BYTES)
        except OSError as exc:
            if exc.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                return b"", None
            raise
        return data, address

    def _on_readable(self) -> None:
        conn = self._conn
        if conn is None:
            return
        for _ in range(_MAX_DATAGRAMS_PER_WAKE):
            try:
                data, address = self._receive(conn)
            except OSError as exc:
                self.error = exc
                self._on_bad(f"receive failed: {exc}")
                return
            if not data:
                return
            try:
                # parse_buffer returns every message in the datagram (recv_msg would return one).
                msgs = conn.mav.parse_buffer(data) or ()
            except Exception as exc:  # hostile bytes can trip more than MAVError in pymavlink
                msgs = ()
                self._on_bad(f"unparseable datagram: {exc!r}")
            if self._datagrams and conn.mav.buf_len() > 0:
                # A MAVLink packet never spans UDP datagrams: a tail that promises more bytes is
                # garbage, and keeping it would swallow the start of the next, good datagram.
                _reset_parser(conn.mav)
                self._on_bad("truncated packet at the end of a datagram")
            for msg in msgs:
                if msg.get_type() in ("BAD_DATA", "UNKNOWN"):
                    self._on_bad(f"{msg.get_type()}: {getattr(msg, 'reason', 'unknown message id')}")
                    continue
                if address is not None:
                    # A message that passed the parser (with signing on: correctly signed) makes
                    # its sender a peer; before that it gets nothing back.
                    self.peers.heard(address)  # type: ignore[union-attr]
                try:
                    self._on_message(msg)
                except Exception as exc:
                    # One odd message must not take the reader down; the caller counts it.
                    log.exception("MAVLink handler failed on %s", msg.get_type())
                    self._on_bad(f"handler failed on {msg.get_type()}: {exc!r}")


def _reset_parser(mav: mavlink2.MAVLink) -> None:
    """Drop a partial packet from pymavlink's parser (its initial state, see MAVLink.__init__)."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink2.HEADER_LEN_V1 + 2


def _pack(mav: mavlink2.MAVLink, msgs: list[Message]) -> list[bytes]:
    """Pack ``msgs`` in order into chunks of at most ``_MAX_DATAGRAM`` bytes.

    Does what ``MAVLink.send`` does per message (pack, which signs; advance the sequence number;
    count) but leaves the writing to the caller, so several messages share one datagram.
    """
    chunks: list[bytes] = []
    current = bytearray()
    for msg in msgs:
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
        if current and len(current) + len(buf) > _MAX_DATAGRAM:
            chunks.append(bytes(current))
            current = bytearray()
        current += buf
    if current:
        chunks.append(bytes(current))
    return chunks
