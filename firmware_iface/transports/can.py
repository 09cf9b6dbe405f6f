"""``can:`` link: the bridge side of the MULLAYA CAN profile over python-can and cantools.

URL: ``can:<python-can interface>:<channel>[?option=value&...]``, e.g. ``can:virtual:vehicle``,
``can:socketcan:can0`` or ``can:udp_multicast:239.74.163.2`` (only inside a private network
namespace). Options go to ``can.Bus``.
"""

from __future__ import annotations

import asyncio
import random
import time
from typing import Any

from firmware_iface.clock import Clock
from firmware_iface.errors import CommandRefused, LinkConfigError, LinkError, MessageError
from firmware_iface.link import Link
from firmware_iface.messages import ActuatorCommand
from firmware_iface.registry import split_url
from firmware_iface.transports.can_codec import (
    VEHICLE_FRAMES,
    StatusAssembler,
    TelemetryAssembler,
    counter_delta,
)
from firmware_iface.transports.can_io import CanEndpoint, parse_can_url

HEARTBEAT_PERIOD_S = 1.0
"""Period of MLY_BRIDGE_HB, s."""
ARM_RETRY_S = 0.5
"""MLY_ARM_REQ is resent (same RequestSeq) if no MLY_ARM_ACK came within this long, s."""


class CanLink(Link):
    """Operator-side CAN link to one MULLAYA vehicle.

    Args:
        url: ``can:<interface>:<channel>[?options]``.
        clock: time source (wall clock by default).
        **bus_options: extra ``can.Bus`` keyword arguments (win over the URL's).

    Raises:
        LinkConfigError: malformed URL.
    """

    def __init__(self, url: str, *, clock: Clock | None = None, **bus_options: Any) -> None:
        super().__init__(url, clock=clock)
        scheme, rest = split_url(url)
        if scheme != "can":
            raise LinkConfigError(f"{url!r} is not a can: URL (e.g. can:virtual:vehicle)")
        interface, channel, kwargs = parse_can_url(rest)
        kwargs.update(bus_options)
        self._endpoint = CanEndpoint(interface, channel, accept=VEHICLE_FRAMES, on_frame=self._on_frame,
                                     on_bad=self._count_dropped, on_lost=self._declare_lost, bus_kwargs=kwargs)
        codec = self._endpoint.codec
        self._telemetry = TelemetryAssembler(codec)
        self._status = StatusAssembler(codec)
        self._first_heartbeat = asyncio.Event()
        self._counters: dict[str, int] = {}
        self._arm_seq = random.randrange(256)  # so a new link's first request is never taken for a retry
        self._acks: dict[int, asyncio.Future[tuple[int, bool]]] = {}
        self._last_hb_counter: int | None = None
        self._beat_task: asyncio.Task[None] | None = None
        self._started = time.monotonic()

    async def _connect(self) -> None:
        await self._endpoint.open()
        self._beat_task = asyncio.create_task(self._beat(), name=f"can-heartbeat {self.url}")
        await self._first_heartbeat.wait()

    async def _close(self) -> None:
        task, self._beat_task = self._beat_task, None
        await self._cancel_background(task, self._acks.values())
        await self._endpoint.close()

    def _next_counter(self, name: str) -> int:
        value = (self._counters.get(name, -1) + 1) & 0xF
        self._counters[name] = value
        return value

    async def _send_command(self, command: ActuatorCommand) -> None:
        try:
            frame = self._endpoint.codec.command_frame(command, self._next_counter("MLY_ACT_CMD"))
        except MessageError as exc:
            raise LinkError(f"{self.url}: command does not fit MLY_ACT_CMD: {exc}") from exc
        self._endpoint.send(frame)

    async def _set_armed(self, armed: bool) -> None:
        self._arm_seq = (self._arm_seq + 1) & 0xFF
        seq = self._arm_seq
        fut: asyncio.Future[tuple[int, bool]] = asyncio.get_running_loop().create_future()
        self._acks[seq] = fut
        try:
            while True:
                # The caller's _bounded() owns the overall timeout; here we only pace retries.
                frame = self._endpoint.codec.encode("MLY_ARM_REQ", {"Arm": int(armed), "RequestSeq": seq},
                                                    self._next_counter("MLY_ARM_REQ"))
                self._endpoint.send(frame)
                done, _ = await asyncio.wait({fut}, timeout=ARM_RETRY_S)
                if done:
                    break
        finally:
            self._acks.pop(seq, None)
        result, _ = fut.result()
        if result != 0:
            raise CommandRefused(f"{self.url}: vehicle refused to {'arm' if armed else 'disarm'}")

    async def _beat(self) -> None:
        while True:
            uptime = min(time.monotonic() - self._started, 4294967.0)
            self._endpoint.send(self._endpoint.codec.encode(
                "MLY_BRIDGE_HB", {"Uptime": uptime}, self._next_counter("MLY_BRIDGE_HB")))
            await asyncio.sleep(HEARTBEAT_PERIOD_S)

    # ----- receive path (loop thread) ----------------------------------------------------------
    def _on_frame(self, name: str, signals: dict[str, Any]) -> None:
        if name == "MLY_ARM_ACK":
            fut = self._acks.get(int(signals["RequestSeq"]))
            if fut is not None and not fut.done():
                fut.set_result((int(signals["Result"]), bool(signals["Armed"])))
            return
        if name == "MLY_VEHICLE_HB":
            counter = int(signals["Counter"])
            if self._last_hb_counter is not None and counter_delta(counter, self._last_hb_counter) == 0:
                self._count_dropped("stale MLY_VEHICLE_HB (counter repeated)")
                return
            self._last_hb_counter = counter
            self._deliver_heartbeat()
            self._first_heartbeat.set()
        status = self._status.feed(name, signals)
        if status is not None:
            self._deliver_status(status)
            return
        try:
            tel = self._telemetry.feed(name, signals)
        except LinkError as exc:
            self._count_dropped(str(exc))
            return
        if tel is not None:
            self._deliver_telemetry(tel)
