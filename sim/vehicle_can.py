"""The vehicle end of the MULLAYA CAN profile: a firmware served on a python-can bus in real time.

In tests and ``hil sil --can virtual:vehicle`` the bus is python-can's in-process ``virtual``
interface; across processes it may be ``udp_multicast``, but only inside a private network
namespace (multicast would otherwise leave through the real network interface).
"""

from __future__ import annotations

import logging
import time
from typing import Any

from firmware_iface.errors import LinkError, MessageError
from firmware_iface.messages import Telemetry, VehicleStatus
from firmware_iface.transports.can_codec import BRIDGE_FRAMES, MAX_COUNTER_DELTA, counter_delta
from firmware_iface.transports.can_io import CanEndpoint, parse_can_url
from firmware_iface.vehicle import TICK_S, VehicleFirmware, VehicleLoop

log = logging.getLogger(__name__)

_BRIDGE_SILENCE_S = 2.0
"""A bridge heartbeat after this long without one is a new bridge, s."""
_ARM_RETRY_WINDOW_S = 2.0
"""An arm request repeating the last RequestSeq within this long is a retry, answered, not re-applied."""


class CanVehicle(VehicleLoop):
    """Serves ``firmware`` on one CAN bus.

    Args:
        firmware: the vehicle logic (``sim.firmware.Firmware``).
        bus: ``<interface>:<channel>[?options]``, e.g. ``virtual:vehicle``.
        speed: plant seconds per wall second.
        reply_on_command: also publish a telemetry snapshot right after each accepted command.
    """

    def __init__(self, firmware: VehicleFirmware, bus: str = "virtual:vehicle", *, speed: float = 1.0,
                 reply_on_command: bool = False, tick_s: float = TICK_S, **bus_options: Any) -> None:
        super().__init__(firmware, speed=speed, tick_s=tick_s)
        interface, channel, kwargs = parse_can_url(bus)
        kwargs.update(bus_options)
        self.reply_on_command = reply_on_command
        self.dropped = 0
        """Frames dropped as corrupt (CRC, length) or error frames; not counted as commands."""
        self.bus_error: LinkError | None = None
        self._endpoint = CanEndpoint(interface, channel, accept=BRIDGE_FRAMES, on_frame=self._on_frame,
                                     on_bad=self._on_bad, on_lost=self._on_lost, bus_kwargs=kwargs)
        self._codec = self._endpoint.codec
        self._tel_counter = 0
        self._hb_counter = 0
        self._ack_counter = 0
        self._last_cmd: tuple[int, float] | None = None  # (counter, wall time) of the last accepted command
        self._bridge_heard_s: float | None = None
        self._last_arm: tuple[int, int, bool, float] | None = None  # (seq, result, armed, wall time)

    async def _open(self) -> None:
        await self._endpoint.open()

    async def _close(self) -> None:
        await self._endpoint.close()

    def _send(self, frames: list[Any]) -> None:
        try:
            for frame in frames:
                self._endpoint.send(frame)
        except LinkError as exc:
            # A vehicle keeps running when its bus fails; the bridge sees the silence.
            self.bus_error = exc
            log.warning("%s", exc)

    def _publish_telemetry(self, telemetry: Telemetry) -> None:
        self._tel_counter = (self._tel_counter + 1) & 0xF
        try:
            frames = self._codec.telemetry_frames(telemetry, self._tel_counter)
        except MessageError as exc:
            log.warning("telemetry not sent: %s", exc)
            return
        self._send(frames)

    def _publish_status(self, status: VehicleStatus) -> None:
        self._hb_counter = (self._hb_counter + 1) & 0xF
        self._send(self._codec.status_frames(status, self._hb_counter))

    def _on_bad(self, reason: str) -> None:
        self.dropped += 1
        if "MLY_ACT_CMD" in reason:
            # A corrupt actuator command is a command we refused: the status counts it.
            self.firmware.reject_command(f"can: {reason}")

    def _on_lost(self, error: LinkError) -> None:
        self.bus_error = error
        log.warning("%s", error)

    def _on_frame(self, name: str, signals: dict[str, Any]) -> None:
        if name == "MLY_ACT_CMD":
            self._on_command(signals)
        elif name == "MLY_ARM_REQ":
            self._on_arm(signals)
        elif name == "MLY_BRIDGE_HB":
            now = time.monotonic()
            if self._bridge_heard_s is None or now - self._bridge_heard_s > _BRIDGE_SILENCE_S:
                # A (re)appearing bridge gets our heartbeat now, not at the next 1 Hz beat.
                self.publish_status_now()
            self._bridge_heard_s = now

    def _on_command(self, signals: dict[str, Any]) -> None:
        counter, now = int(signals["Counter"]), time.monotonic()
        last = self._last_cmd
        # After a deadman's worth of silence any counter is fresh (the bridge may have restarted).
        resync_s = float(getattr(self.firmware, "deadman_s", 0.5)) / self.speed
        if last is not None and now - last[1] < resync_s:
            if not 0 < counter_delta(counter, last[0]) <= MAX_COUNTER_DELTA:
                self.firmware.reject_command(f"can: stale MLY_ACT_CMD (counter {counter} after {last[0]})")
                return
        try:
            cmd = self._codec.decode_command(signals, self.firmware.time_s)
        except MessageError as exc:
            self.firmware.reject_command(f"can: {exc}")
            return
        self._last_cmd = (counter, now)
        self.apply_command(cmd)

    def _on_arm(self, signals: dict[str, Any]) -> None:
        seq, armed, now = int(signals["RequestSeq"]), bool(signals["Arm"]), time.monotonic()
        last = self._last_arm
        if last is not None and last[0] == seq and last[2] == armed and now - last[3] < _ARM_RETRY_WINDOW_S:
            result = last[1]  # a retry of the request we already answered
        else:
            result = 0 if self.firmware.set_armed(armed) else 1
            self._last_arm = (seq, result, armed, now)
        self.publish_status_now()
        self._ack_counter = (self._ack_counter + 1) & 0xF
        self._send([self._codec.encode("MLY_ARM_ACK", {
            "Armed": int(self.firmware.status().armed), "Result": result, "RequestSeq": seq}, self._ack_counter)])
