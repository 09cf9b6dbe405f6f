"""The vehicle side of a link: what a wire server needs from the firmware, and its real-time loop.

A vehicle server (``sim.vehicle_mavlink``, ``sim.vehicle_can``) owns one transport endpoint and
one firmware object (``sim.firmware.Firmware`` or a test double). This module holds the part that
does not depend on the wire: the firmware protocol and the fixed-rate loop that steps the
firmware in real time (or ``speed`` times faster) and asks the transport to publish.
"""

from __future__ import annotations

import abc
import asyncio
import time
from typing import Protocol, runtime_checkable

from firmware_iface.messages import ActuatorCommand, Telemetry, VehicleStatus

TICK_S = 0.05
"""Plant time advanced per loop tick, s (telemetry is published once per tick: 20 Hz)."""

HEARTBEAT_PERIOD_S = 1.0
"""Wall-clock period of the vehicle heartbeat and status, s (MAVLink's customary 1 Hz)."""


@runtime_checkable
class VehicleFirmware(Protocol):
    """The vehicle-side logic every transport shares (``sim.firmware.Firmware`` is one)."""

    @property
    def time_s(self) -> float:
        """Vehicle time, s."""
        ...

    def handle_command(self, command: ActuatorCommand) -> bool:
        """Apply one valid set-point and feed the deadman; False (and counted) while disarmed."""
        ...

    def reject_command(self, reason: str) -> None:
        """Count one command dropped as invalid, unsigned or stale."""
        ...

    def set_armed(self, armed: bool) -> bool:
        """Arm or disarm; True if accepted."""
        ...

    def step(self, duration_s: float) -> None:
        """Advance the plant by ``duration_s`` s and enforce the deadman."""
        ...

    def telemetry(self) -> Telemetry | None:
        """The current telemetry snapshot, or None while telemetry is in dropout."""
        ...

    def status(self) -> VehicleStatus:
        """The vehicle's own status."""
        ...


class VehicleLoop(abc.ABC):
    """Steps a firmware at a fixed rate and publishes over one transport.

    Every ``TICK_S / speed`` s of wall time the firmware advances ``TICK_S`` s and the transport
    publishes its telemetry; every ``HEARTBEAT_PERIOD_S`` s (wall) it publishes the status. A
    late tick is not made up beyond one period: the plant then runs slower than asked rather than
    in bursts. Subclasses implement ``_open``, ``_close``, ``_publish_telemetry`` and
    ``_publish_status``; their receive path calls the firmware directly.
    """

    def __init__(self, firmware: VehicleFirmware, *, speed: float = 1.0, tick_s: float = TICK_S) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed}")
        self.firmware = firmware
        self.speed = float(speed)
        self.tick_s = float(tick_s)
        self.overruns = 0
        self.failure: BaseException | None = None
        self._task: asyncio.Task[None] | None = None
        self._last_status: VehicleStatus | None = None

    async def start(self) -> None:
        """Open the transport and start the loop."""
        await self._open()
        self._task = asyncio.create_task(self._run(), name=f"{type(self).__name__}.loop")

    async def stop(self) -> None:
        """Stop the loop and close the transport; safe to call twice."""
        task, self._task = self._task, None
        if task is not None:
            task.cancel()
            await asyncio.wait({task})
            if not task.cancelled() and task.exception() is not None:
                self.failure = task.exception()
        await self._close()

    async def __aenter__(self) -> "VehicleLoop":
        await self.start()
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.stop()

    async def serve(self, duration_s: float | None = None) -> None:
        """Run until ``duration_s`` s of wall time passed (forever if None) or the loop failed."""
        if self._task is None:
            raise RuntimeError("serve() needs start() first")
        done, _ = await asyncio.wait({self._task}, timeout=duration_s)
        if done:
            self._task.result()

    reply_on_command: bool = False

    def apply_command(self, command: ActuatorCommand) -> None:
        """Hand a decoded, valid command to the firmware; publish what changed (status, and with
        ``reply_on_command`` a telemetry snapshot at once)."""
        self.firmware.handle_command(command)
        if self.status_changed():
            self.publish_status_now()
        if self.reply_on_command:
            tel = self.firmware.telemetry()
            if tel is not None:
                self._publish_telemetry(tel)

    def publish_status_now(self) -> None:
        """Publish the status at once (after arm, disarm or a deadman change)."""
        status = self.firmware.status()
        self._last_status = status
        self._publish_status(status)

    def status_changed(self) -> bool:
        """True when arm state, deadman or faults differ from the last published status."""
        status = self.firmware.status()
        last = self._last_status
        return last is None or (status.arm_state, status.deadman, status.faults) != (
            last.arm_state,
            last.deadman,
            last.faults,
        )

    async def _run(self) -> None:
        period = self.tick_s / self.speed
        next_tick = time.monotonic()
        next_beat = next_tick
        while True:
            self.firmware.step(self.tick_s)
            tel = self.firmware.telemetry()
            if tel is not None:
                self._publish_telemetry(tel)
            now = time.monotonic()
            if now >= next_beat or self.status_changed():
                self.publish_status_now()
                next_beat = now + HEARTBEAT_PERIOD_S
            next_tick += period
            if next_tick < now - period:
                # Fell behind by more than a tick (GC pause, loaded CI): drop the backlog.
                self.overruns += 1
                next_tick = now
            await asyncio.sleep(max(0.0, next_tick - time.monotonic()))

    @abc.abstractmethod
    async def _open(self) -> None:
        """Open the transport endpoint."""

    @abc.abstractmethod
    async def _close(self) -> None:
        """Close the transport endpoint (may be called twice)."""

    @abc.abstractmethod
    def _publish_telemetry(self, telemetry: Telemetry) -> None:
        """Queue one telemetry snapshot for sending."""

    @abc.abstractmethod
    def _publish_status(self, status: VehicleStatus) -> None:
        """Queue the heartbeat and status for sending."""
