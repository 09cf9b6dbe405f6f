"""The async vehicle link: one small interface over every transport (MAVLink, CAN, SIL).

Shape borrowed from python-can's ``BusABC``: the public methods here own timeouts, bookkeeping
and fan-out of telemetry; a transport implements only the underscore hooks and reports what it
receives through ``_deliver_*``. Links are async context managers and ``close()`` is idempotent.
"""

from __future__ import annotations

import abc
import asyncio
import collections
import time
from collections.abc import AsyncIterator, Coroutine, Iterable
from dataclasses import dataclass, field
from typing import Any

from firmware_iface.clock import Clock, MonotonicClock
from firmware_iface.errors import LinkError, LinkLost, LinkTimeout
from firmware_iface.messages import ActuatorCommand, Telemetry, VehicleStatus

DEFAULT_TIMEOUT_S = 5.0
"""Default bound on connect, arm and disarm waits, s."""

HEARTBEAT_LOSS_S = 3.0
"""No heartbeat from the vehicle for this long means the link is lost, s."""

_RATE_WINDOW_S = 2.0


async def _cancel_and_wait(task: asyncio.Future[Any]) -> None:
    """Cancel ``task`` and wait for it to finish, without hiding our own cancellation."""
    if task.done():
        if not task.cancelled():
            task.exception()  # mark retrieved; the caller reads the result if it wants it
        return
    task.cancel()
    try:
        await asyncio.wait({task})
    finally:
        if task.done() and not task.cancelled():
            task.exception()


@dataclass(frozen=True, slots=True)
class LinkHealth:
    """A snapshot of link health.

    Attributes:
        connected: True between a successful ``connect()`` and ``close()`` or loss.
        heartbeat_age_s: time since the last vehicle heartbeat, s (None before the first).
        rx_rates_hz: received message rate per kind over the last 2 s, Hz.
        rx_count: messages received and accepted.
        tx_count: messages sent.
        dropped: received frames dropped as corrupt, stale, unsigned or unparseable.
        last_error: text of the last transport error, if any.
    """

    connected: bool
    heartbeat_age_s: float | None
    rx_rates_hz: dict[str, float] = field(default_factory=dict)
    rx_count: int = 0
    tx_count: int = 0
    dropped: int = 0
    last_error: str | None = None


class Link(abc.ABC):
    """Operator-side connection to one vehicle (or the SIL plant).

    Subclasses implement ``_connect``, ``_close``, ``_send_command`` and ``_set_armed`` and call
    ``_deliver_telemetry``, ``_deliver_status``, ``_deliver_heartbeat`` and ``_count_dropped``
    from their receive path.
    """

    url: str = ""

    heartbeat_timeout_s: float | None = HEARTBEAT_LOSS_S
    """Declare the link lost after this long without a vehicle heartbeat, s (None: never).

    The watchdog runs on wall-clock time, so it stays off for links with a virtual clock.
    """

    def __init__(self, url: str = "", *, clock: Clock | None = None) -> None:
        self.url = url
        self.clock: Clock = clock if clock is not None else MonotonicClock()
        self._connected = False
        self._closed = False
        self._latest_telemetry: Telemetry | None = None
        self._latest_status: VehicleStatus | None = None
        self._subscribers: set[asyncio.Queue[Telemetry | BaseException]] = set()
        self._status_changed = asyncio.Event()
        self._last_heartbeat: float | None = None
        self._rx_times: dict[str, collections.deque[float]] = {}
        self._rx_count = 0
        self._tx_count = 0
        self._dropped = 0
        self._last_error: str | None = None
        self._lost: LinkError | None = None
        # Set on loss or close so that bounded waits (arm, disarm) end at once instead of timing out.
        self._ended = asyncio.Event()
        self._watchdog: asyncio.Task[None] | None = None

    # ----- lifecycle -------------------------------------------------------------------------
    async def connect(self, timeout: float = DEFAULT_TIMEOUT_S) -> None:
        """Open the transport and wait for the vehicle's first heartbeat.

        Raises:
            LinkTimeout: no heartbeat within ``timeout`` s.
            LinkError: the transport could not be opened.
        """
        if self._closed:
            raise LinkError(f"{self.url}: link is closed")
        try:
            await asyncio.wait_for(self._connect(), timeout)
        except TimeoutError as exc:
            await self.close()
            raise LinkTimeout(f"{self.url}: no heartbeat from the vehicle within {timeout:g} s"
                              f"{self._timeout_hint()}") from exc
        except BaseException:
            await self.close()
            raise
        self._connected = True
        if self.heartbeat_timeout_s is not None and not self.clock.virtual:
            self._watchdog = asyncio.create_task(self._watch_heartbeat())

    async def close(self) -> None:
        """Close the transport; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        self._connected = False
        self._ended.set()
        watchdog, self._watchdog = self._watchdog, None
        try:
            if watchdog is not None:
                await _cancel_and_wait(watchdog)
            await self._close()
        finally:
            self._fail_subscribers(LinkError(f"{self.url}: link closed"))

    async def __aenter__(self) -> "Link":
        await self.connect()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.close()

    # ----- commands --------------------------------------------------------------------------
    async def arm(self, timeout: float = DEFAULT_TIMEOUT_S) -> None:
        """Ask the vehicle to apply actuator commands and wait for its acknowledgement.

        Raises:
            CommandRefused: the vehicle rejected the request.
            LinkTimeout: no answer within ``timeout`` s.
        """
        await self._bounded(self._set_armed(True), timeout, "arm")

    async def disarm(self, timeout: float = DEFAULT_TIMEOUT_S) -> None:
        """Ask the vehicle to stop applying commands (propeller off, fins neutral) and wait for the ack.

        Raises:
            CommandRefused: the vehicle rejected the request.
            LinkTimeout: no answer within ``timeout`` s.
        """
        await self._bounded(self._set_armed(False), timeout, "disarm")

    async def send_command(self, command: ActuatorCommand) -> None:
        """Send one actuator set-point (fire and forget; the vehicle's feedback shows the effect).

        Raises:
            LinkLost: the link was lost or closed.
        """
        self._check_usable()
        await self._send_command(command)
        self._tx_count += 1

    # ----- telemetry -------------------------------------------------------------------------
    @property
    def latest_telemetry(self) -> Telemetry | None:
        """The most recent telemetry snapshot, or None before the first."""
        return self._latest_telemetry

    @property
    def status(self) -> VehicleStatus | None:
        """The most recent vehicle status, or None before the first."""
        return self._latest_status

    async def next_telemetry(self, timeout: float = DEFAULT_TIMEOUT_S) -> Telemetry:
        """Wait for the next telemetry snapshot.

        Raises:
            LinkTimeout: none arrived within ``timeout`` s.
            LinkLost: the link was lost or closed while waiting.
        """
        async for tel in self._iter_telemetry(timeout):
            return tel
        raise LinkLost(f"{self.url}: telemetry stream ended")  # pragma: no cover - iterator never ends quietly

    def telemetry(self, timeout: float | None = None) -> AsyncIterator[Telemetry]:
        """Stream of telemetry snapshots as they arrive.

        Args:
            timeout: if given, raise ``LinkTimeout`` when no snapshot arrives for this long, s.
        """
        return self._iter_telemetry(timeout)

    async def _iter_telemetry(self, timeout: float | None) -> AsyncIterator[Telemetry]:
        queue: asyncio.Queue[Telemetry | BaseException] = asyncio.Queue(maxsize=256)
        self._subscribers.add(queue)
        try:
            while True:
                self._check_usable()
                try:
                    item = await asyncio.wait_for(queue.get(), timeout)
                except TimeoutError as exc:
                    raise LinkTimeout(f"{self.url}: no telemetry for {timeout:g} s") from exc
                if isinstance(item, BaseException):
                    raise item
                yield item
        finally:
            self._subscribers.discard(queue)

    def health(self) -> LinkHealth:
        """A snapshot of heartbeat age, message rates and drop counts."""
        now = time.monotonic()
        rates = {}
        for kind, stamps in self._rx_times.items():
            while stamps and now - stamps[0] > _RATE_WINDOW_S:
                stamps.popleft()
            rates[kind] = len(stamps) / _RATE_WINDOW_S
        age = None if self._last_heartbeat is None else now - self._last_heartbeat
        return LinkHealth(
            connected=self._connected and self._lost is None,
            heartbeat_age_s=age,
            rx_rates_hz=rates,
            rx_count=self._rx_count,
            tx_count=self._tx_count,
            dropped=self._dropped,
            last_error=self._last_error,
        )

    # ----- for transports --------------------------------------------------------------------
    def _count_rx(self, kind: str) -> None:
        self._rx_count += 1
        self._rx_times.setdefault(kind, collections.deque(maxlen=4096)).append(time.monotonic())

    def _deliver_telemetry(self, telemetry: Telemetry) -> None:
        self._latest_telemetry = telemetry
        self._count_rx("telemetry")
        for queue in list(self._subscribers):
            if queue.full():
                # A slow consumer loses its oldest snapshot, never blocks the receive path.
                queue.get_nowait()
            queue.put_nowait(telemetry)

    def _deliver_status(self, status: VehicleStatus) -> None:
        self._latest_status = status
        self._count_rx("status")
        self._status_changed.set()

    def _deliver_heartbeat(self) -> None:
        self._last_heartbeat = time.monotonic()
        self._count_rx("heartbeat")

    def _count_dropped(self, reason: str) -> None:
        self._dropped += 1
        self._last_error = reason

    def _declare_lost(self, error: LinkError) -> None:
        """Mark the link unusable and wake every waiter with ``error``."""
        if self._lost is None:
            self._lost = error
            self._last_error = str(error)
            self._ended.set()
            self._fail_subscribers(error)

    async def _watch_heartbeat(self) -> None:
        # Polling is enough: loss is judged to a quarter of the timeout, and no timer per heartbeat.
        # The timeout is read at each check, so it may be changed on a connected link.
        while self._lost is None:
            timeout_s = self.heartbeat_timeout_s
            if timeout_s is None:
                return
            await asyncio.sleep(min(0.25, timeout_s / 4.0))
            last = self._last_heartbeat
            if last is not None and time.monotonic() - last > timeout_s:
                self._declare_lost(LinkLost(f"{self.url}: no heartbeat from the vehicle for {timeout_s:g} s"))

    def _fail_subscribers(self, error: BaseException) -> None:
        for queue in list(self._subscribers):
            if queue.full():
                queue.get_nowait()
            queue.put_nowait(error)

    def _check_usable(self) -> None:
        if self._lost is not None:
            raise self._lost
        if self._closed:
            raise LinkLost(f"{self.url}: link is closed")

    async def _bounded(self, coro: Coroutine[Any, Any, None], timeout: float, what: str) -> None:
        """Run ``coro`` for at most ``timeout`` s; end early with the loss error if the link ends."""
        try:
            self._check_usable()
        except BaseException:
            coro.close()
            raise
        work = asyncio.ensure_future(coro)
        ended = asyncio.ensure_future(self._ended.wait())
        try:
            done, _ = await asyncio.wait({work, ended}, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
        finally:
            await _cancel_and_wait(work)
            await _cancel_and_wait(ended)
        if work in done:
            work.result()
            return
        if ended in done:
            self._check_usable()
            raise LinkLost(f"{self.url}: link ended during {what}")
        raise LinkTimeout(f"{self.url}: no answer to {what} within {timeout:g} s{self._timeout_hint()}")

    @staticmethod
    async def _cancel_background(task: asyncio.Task[None] | None, pending: Iterable[asyncio.Future[Any]]) -> None:
        """Cancel a transport's background task (and wait for it) and its pending request futures."""
        if task is not None:
            task.cancel()
            await asyncio.wait({task})
        for fut in pending:
            fut.cancel()

    # ----- transport hooks -------------------------------------------------------------------
    def _timeout_hint(self) -> str:
        """Text appended to a timeout's message: the transport's guess at why the vehicle is silent."""
        return ""

    @abc.abstractmethod
    async def _connect(self) -> None:
        """Open the transport and return once the vehicle's first heartbeat arrived."""

    @abc.abstractmethod
    async def _close(self) -> None:
        """Release the transport (called once)."""

    @abc.abstractmethod
    async def _send_command(self, command: ActuatorCommand) -> None:
        """Put one actuator command on the wire."""

    @abc.abstractmethod
    async def _set_armed(self, armed: bool) -> None:
        """Request arm/disarm and return once acknowledged; raise CommandRefused on rejection."""
