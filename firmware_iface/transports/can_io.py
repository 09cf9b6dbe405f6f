"""A python-can bus on the asyncio loop, shared by the bridge link and the vehicle server.

Like python-can's ``Notifier``, the bus is watched with ``loop.add_reader`` when it has a file
descriptor (socketcan, udp_multicast) and by a reader thread otherwise (``virtual``); unlike it,
the reader drains every frame already waiting and hands them to the loop thread as one batch, so
an 8-frame telemetry snapshot usually costs one thread hand-off, not eight.
The MULLAYA codec and all sends run on the loop thread.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Callable
from typing import Any
from urllib.parse import parse_qsl

import can

from firmware_iface.errors import FrameError, LinkConfigError, LinkError, LinkLost
from firmware_iface.transports.can_codec import CanCodec

log = logging.getLogger(__name__)

CAN_ERR_BUSOFF = 0x40
"""SocketCAN error class bit (in an error frame's id) for a controller that went bus-off."""
_READER_POLL_S = 0.1
"""Reader thread's receive timeout: how long close() may wait for it, s."""
_MAX_BATCH = 256
_SEND_TIMEOUT_S = 0.005


def parse_can_url(rest: str) -> tuple[str, str, dict[str, Any]]:
    """``<interface>:<channel>[?key=value&...]`` -> interface, channel, bus keyword arguments.

    Values ``true``/``false`` and numbers are converted; everything else stays a string.

    Raises:
        LinkConfigError: no interface or no channel.
    """
    body, _, query = rest.partition("?")
    interface, _, channel = body.partition(":")
    if not interface or not channel:
        raise LinkConfigError(f"CAN URL needs can:<interface>:<channel>, got 'can:{rest}'")
    kwargs: dict[str, Any] = {}
    try:
        pairs = parse_qsl(query, strict_parsing=True) if query else []
    except ValueError as exc:
        raise LinkConfigError(f"bad CAN URL options {query!r}: {exc}") from exc
    for key, value in pairs:
        kwargs[key] = _convert(value)
    return interface, channel, kwargs


def _convert(value: str) -> Any:
    if value.lower() in ("true", "false"):
        return value.lower() == "true"
    for kind in (int, float):
        try:
            return kind(value)
        except ValueError:
            pass
    return value


class CanEndpoint:
    """One python-can bus speaking the MULLAYA profile.

    Args:
        interface, channel, bus_kwargs: passed to ``can.Bus``.
        accept: names of the frames this side consumes; frames we sent ourselves (which
            ``udp_multicast`` loops back) and frames for the other direction are ignored.
        on_frame: called on the loop thread with (name, signals) of each valid frame.
        on_bad: called with a reason for each corrupt frame (CRC, length) and each error frame.
        on_lost: called once when the bus fails (bus-off, receive error).
    """

    def __init__(self, interface: str, channel: str, *, accept: frozenset[str],
                 on_frame: Callable[[str, dict[str, Any]], None], on_bad: Callable[[str], None],
                 on_lost: Callable[[LinkError], None], bus_kwargs: dict[str, Any] | None = None) -> None:
        self.interface = interface
        self.channel = channel
        self.codec = CanCodec()
        self._accept_ids = frozenset(self.codec.frame_id(n) for n in accept)
        self._bus_kwargs = dict(bus_kwargs or {})
        self._on_frame_cb = on_frame
        self._on_bad = on_bad
        self._on_lost = on_lost
        self._bus: can.BusABC | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._fd: int | None = None
        self._thread: threading.Thread | None = None
        self._stopping = threading.Event()
        self.sent = 0
        self.bus_errors = 0

    async def open(self) -> None:
        """Open the bus and start receiving.

        Raises:
            LinkConfigError: unknown interface or bad options.
            LinkError: the bus could not be opened.
        """
        try:
            self._bus = can.Bus(interface=self.interface, channel=self.channel, **self._bus_kwargs)
        except (ValueError, TypeError, ImportError, NotImplementedError) as exc:
            raise LinkConfigError(f"cannot open CAN bus {self.interface}:{self.channel}: {exc}") from exc
        except (can.CanError, OSError) as exc:
            raise LinkError(f"cannot open CAN bus {self.interface}:{self.channel}: {exc}") from exc
        self._loop = asyncio.get_running_loop()
        try:
            fd = self._bus.fileno()
        except NotImplementedError:
            fd = -1
        if fd >= 0:
            self._fd = fd
            self._loop.add_reader(fd, self._drain_on_loop)
        else:
            self._thread = threading.Thread(target=self._read_in_thread, args=(self._bus, self._loop),
                                            name=f"can-reader {self.interface}:{self.channel}", daemon=True)
            self._thread.start()

    def send(self, frame: can.Message) -> None:
        """Put one frame on the bus.

        Raises:
            LinkError: the bus refused it (bus-off, buffer full, closed).
        """
        if self._bus is None:
            raise LinkError(f"CAN bus {self.interface}:{self.channel} is not open")
        try:
            self._bus.send(frame, timeout=_SEND_TIMEOUT_S)
        except can.CanError as exc:
            raise LinkError(f"CAN send on {self.interface}:{self.channel} failed: {exc}") from exc
        self.sent += 1

    async def close(self) -> None:
        """Stop receiving and shut the bus down; safe to call twice."""
        self._stopping.set()
        if self._fd is not None and self._loop is not None:
            self._loop.remove_reader(self._fd)
            self._fd = None
        thread, self._thread = self._thread, None
        if thread is not None:
            # The thread notices within one poll period; join off the loop thread.
            await asyncio.to_thread(thread.join, 2 * _READER_POLL_S + 1.0)
        bus, self._bus = self._bus, None
        if bus is not None:
            bus.shutdown()

    def _read_in_thread(self, bus: can.BusABC, loop: asyncio.AbstractEventLoop) -> None:
        while not self._stopping.is_set():
            try:
                first = bus.recv(_READER_POLL_S)
                if first is None:
                    continue
                batch = [first]
                while len(batch) < _MAX_BATCH and (more := bus.recv(0)) is not None:
                    batch.append(more)
            except Exception as exc:  # the bus failed under us: tell the loop, then stop reading
                if not self._stopping.is_set():
                    _call_soon(loop, self._on_receive_error, exc)
                return
            _call_soon(loop, self._on_batch, batch)

    def _drain_on_loop(self) -> None:
        bus = self._bus
        if bus is None:
            return
        batch: list[can.Message] = []
        try:
            while len(batch) < _MAX_BATCH and (msg := bus.recv(0)) is not None:
                batch.append(msg)
        except Exception as exc:  # noqa: BLE001 - any receive failure means the bus is gone
            self._on_batch(batch)
            self._on_receive_error(exc)
            return
        self._on_batch(batch)

    def _on_batch(self, batch: list[can.Message]) -> None:
        if self._stopping.is_set():
            return
        for frame in batch:
            self._on_frame(frame)

    def _on_frame(self, frame: can.Message) -> None:
        if frame.is_error_frame:
            self.bus_errors += 1
            if frame.arbitration_id & CAN_ERR_BUSOFF:
                self._on_lost(LinkLost(f"CAN bus {self.interface}:{self.channel} went bus-off"))
            else:
                self._on_bad(f"CAN error frame 0x{frame.arbitration_id:x}")
            return
        if frame.arbitration_id not in self._accept_ids:
            return  # other nodes' traffic, the other direction, or our own frames looped back
        try:
            name, signals = self.codec.decode(frame)
        except FrameError as exc:
            self._on_bad(str(exc))
            return
        try:
            self._on_frame_cb(name, signals)
        except Exception as exc:
            # One odd frame must not take the receive path down; the caller counts it.
            log.exception("CAN handler failed on %s", name)
            self._on_bad(f"handler failed on {name}: {exc!r}")

    def _on_receive_error(self, exc: Exception) -> None:
        self._on_lost(LinkLost(f"CAN bus {self.interface}:{self.channel} receive failed: {exc}"))


def _call_soon(loop: asyncio.AbstractEventLoop, callback: Callable[..., None], *args: Any) -> None:
    try:
        loop.call_soon_threadsafe(callback, *args)
    except RuntimeError:
        pass  # the loop closed while the reader was finishing: nobody is left to tell
