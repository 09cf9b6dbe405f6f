"""The vehicle end of the MULLAYA MAVLink profile: a firmware served over pymavlink in real time.

A stock ground station sees a ``MAV_TYPE_SUBMARINE`` with attitude and depth; the bridge's
``mavlink:`` link sees the full profile (``docs/mavlink.md``). Listen with ``udpin:HOST:PORT``
(answers whoever it hears) or send first with ``udpout:HOST:PORT`` (e.g. to MAVProxy's
``--master=udpin:...``).
"""

from __future__ import annotations

import logging
import time

from firmware_iface.errors import MessageError
from firmware_iface.messages import Telemetry, VehicleStatus
from firmware_iface.transports import mavlink_profile as profile
from firmware_iface.transports.mavlink_io import MavEndpoint, Message, mavlink2
from firmware_iface.transports.mavlink_io import signing_key as signing_key_bytes
from firmware_iface.vehicle import TICK_S, VehicleFirmware, VehicleLoop

log = logging.getLogger(__name__)


class MavlinkVehicle(VehicleLoop):
    """Serves ``firmware`` on one MAVLink connection.

    Args:
        firmware: the vehicle logic (``sim.firmware.Firmware``).
        device: pymavlink connection string, e.g. ``udpin:127.0.0.1:14550``.
        speed: plant seconds per wall second.
        signing_key: 32-byte secret or passphrase; when given, only correctly signed messages are
            accepted (the others are counted as rejected commands) and everything sent is signed.
        system_id: the vehicle's MAVLink system id.
        reply_on_command: also publish a telemetry snapshot right after each accepted command,
            so the bridge sees the effect without waiting for the next tick.
    """

    def __init__(self, firmware: VehicleFirmware, device: str, *, speed: float = 1.0,
                 signing_key: bytes | str | None = None, system_id: int = profile.VEHICLE_SYSTEM_ID,
                 reply_on_command: bool = False, tick_s: float = TICK_S) -> None:
        super().__init__(firmware, speed=speed, tick_s=tick_s)
        self.device = device
        self.system_id = system_id
        self.reply_on_command = reply_on_command
        self._key = None if signing_key is None else signing_key_bytes(signing_key)
        self.dropped = 0
        self._peers: set[tuple[int, int]] = set()
        self._last_stamp: dict[int, tuple[int, float]] = {}  # source system -> (time_usec, wall time)
        """Datagrams dropped as garbage (not counted as rejected commands)."""
        self._endpoint = MavEndpoint(
            device, source_system=system_id, source_component=profile.VEHICLE_COMPONENT_ID,
            on_message=self._on_message, on_bad=self._on_bad, key=self._key, link_id=0,
        )

    @property
    def local_port(self) -> int | None:
        """The bound UDP port (for ``udpin:127.0.0.1:0``)."""
        return self._endpoint.local_port

    async def _open(self) -> None:
        await self._endpoint.open()

    async def _close(self) -> None:
        await self._endpoint.close()

    def _publish_telemetry(self, telemetry: Telemetry) -> None:
        try:
            msgs = profile.encode_telemetry(telemetry)
        except MessageError as exc:
            log.warning("telemetry not sent: %s", exc)
            return
        for msg in msgs:
            self._endpoint.send(msg)

    def _publish_status(self, status: VehicleStatus) -> None:
        for msg in profile.encode_status(status):
            self._endpoint.send(msg)

    def _on_bad(self, reason: str) -> None:
        if "signature" in reason:
            # Unsigned or wrongly signed: a command we must not apply, and must count.
            self.firmware.reject_command(f"mavlink: {reason}")
        else:
            self.dropped += 1

    def _on_message(self, msg: Message) -> None:
        kind = msg.get_type()
        if kind == "SET_ACTUATOR_CONTROL_TARGET":
            if msg.target_system not in (0, self.system_id):
                return
            try:
                cmd = profile.decode_command(msg)
            except MessageError as exc:
                self.firmware.reject_command(f"mavlink: {exc}")
                return
            if self._is_stale(msg.get_srcSystem(), msg.time_usec):
                self.firmware.reject_command(f"mavlink: stale command (t = {cmd.time_s:.6f} s, out of order)")
                return
            self.apply_command(cmd)
        elif kind == "COMMAND_LONG":
            if msg.target_system not in (0, self.system_id):
                return
            self._on_command_long(msg)
        elif kind == "HEARTBEAT":
            peer = (msg.get_srcSystem(), msg.get_srcComponent())
            if peer not in self._peers:
                # A new peer gets our heartbeat now, not at the next 1 Hz beat: connect() is quick.
                self._peers.add(peer)
                self.publish_status_now()
        elif kind == "TIMESYNC" and msg.tc1 == 0:
            self._endpoint.send(mavlink2.MAVLink_timesync_message(int(self.firmware.time_s * 1e9) or 1, msg.ts1))

    def _is_stale(self, source: int, time_usec: int) -> bool:
        """True for a command stamped earlier than the last one applied from ``source`` (a replay
        or a reordered datagram). Unstamped (0) commands are not judged; after a deadman's worth of
        silence any stamp is accepted again (the sender may have restarted its clock)."""
        now = time.monotonic()
        last = self._last_stamp.get(source)
        resync_s = float(getattr(self.firmware, "deadman_s", 0.5)) / self.speed
        if time_usec and last is not None and last[0] and time_usec < last[0] and now - last[1] < resync_s:
            return True
        self._last_stamp[source] = (time_usec, now)
        return False

    def _on_command_long(self, msg: Message) -> None:
        if msg.command == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            accepted = self.firmware.set_armed(msg.param1 >= 0.5)
            result = mavlink2.MAV_RESULT_ACCEPTED if accepted else mavlink2.MAV_RESULT_DENIED
            # Status first: when the ACK arrives the bridge already knows the new arm state.
            self.publish_status_now()
        else:
            result = mavlink2.MAV_RESULT_UNSUPPORTED
        self._endpoint.send(mavlink2.MAVLink_command_ack_message(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

