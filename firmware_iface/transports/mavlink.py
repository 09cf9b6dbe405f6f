"""``mavlink:`` link: the bridge side of the MULLAYA MAVLink profile over pymavlink.

URL: ``mavlink:<pymavlink connection string>[?signing_key_file=PATH]``, e.g.
``mavlink:udpout:127.0.0.1:14550`` (send first, to a vehicle that listens with ``udpin``) or
``mavlink:udpin:0.0.0.0:14550``. The signing key's sources are in :mod:`.mavlink_keys`.
"""

from __future__ import annotations

import asyncio
import logging
import time
from urllib.parse import parse_qs

from firmware_iface.clock import Clock
from firmware_iface.errors import CommandRefused, LinkConfigError, LinkError
from firmware_iface.link import Link
from firmware_iface.messages import ActuatorCommand
from firmware_iface.registry import split_url
from firmware_iface.transports import mavlink_profile as profile
from firmware_iface.transports.mavlink_io import MavEndpoint, Message, check_device, mavlink2
from firmware_iface.transports.mavlink_keys import ENV_KEY, ENV_KEY_FILE, URL_OPTION, resolve_key

log = logging.getLogger(__name__)

HEARTBEAT_PERIOD_S = 1.0
"""Period of the bridge's own HEARTBEAT and TIMESYNC request, s."""
ARM_RETRY_S = 0.5
"""COMMAND_LONG is resent (confirmation + 1) if no COMMAND_ACK came within this long, s."""


class MavlinkLink(Link):
    """Operator-side MAVLink 2 link to one MULLAYA vehicle.

    Args:
        url: ``mavlink:<connection string>``.
        clock: time source (wall clock by default).
        signing_key: 32-byte secret or passphrase; when given, everything we send is signed and
            unsigned or wrongly signed vehicle messages are dropped and counted. Without it the
            key comes from the URL's ``signing_key_file`` option or the environment
            (:mod:`.mavlink_keys`); with none of them we neither sign nor enforce.
        source_system: our system id (200 by default; never 255, the ground stations' id).
        target_system: the vehicle's system id.

    Raises:
        LinkConfigError: malformed URL or key.
    """

    def __init__(self, url: str, *, clock: Clock | None = None, signing_key: bytes | str | None = None,
                 source_system: int = profile.BRIDGE_SYSTEM_ID,
                 target_system: int = profile.VEHICLE_SYSTEM_ID) -> None:
        super().__init__(url, clock=clock)
        scheme, device = split_url(url)
        if scheme != "mavlink" or not device:
            raise LinkConfigError(f"{url!r} is not a mavlink: URL (e.g. mavlink:udpout:127.0.0.1:14550)")
        if source_system == 255:
            raise LinkConfigError("system id 255 belongs to ground stations; the bridge needs its own")
        device, _, query = device.partition("?")
        options = _url_options(query)
        self.device = check_device(device)
        self.source_system = source_system
        self.target_system = target_system
        self._key = _key(signing_key, options.get(URL_OPTION))
        self._vehicle_signs = False
        self._heard_vehicle = False
        self._bad_signatures = 0
        self._endpoint: MavEndpoint | None = None
        self._first_heartbeat = asyncio.Event()
        self._telemetry = profile.TelemetryAssembler()
        self._status = profile.StatusAssembler()
        self._acks: dict[int, asyncio.Future[int]] = {}
        self._confirmation = 0
        self._beat_task: asyncio.Task[None] | None = None
        self.timesync_rtt_s: float | None = None
        """Last TIMESYNC round trip, s (None before the first answer)."""

    @property
    def local_port(self) -> int | None:
        """Our bound UDP port, if any."""
        return None if self._endpoint is None else self._endpoint.local_port

    async def _connect(self) -> None:
        self._endpoint = MavEndpoint(
            self.device, source_system=self.source_system, source_component=profile.BRIDGE_COMPONENT_ID,
            on_message=self._on_message, on_bad=self._on_bad, key=self._key, link_id=1,
        )
        await self._endpoint.open()
        self._beat_task = asyncio.create_task(self._beat(), name=f"mavlink-heartbeat {self.device}")
        await self._first_heartbeat.wait()

    async def _close(self) -> None:
        task, self._beat_task = self._beat_task, None
        await self._cancel_background(task, self._acks.values())
        if self._endpoint is not None:
            await self._endpoint.close()

    async def _send_command(self, command: ActuatorCommand) -> None:
        self._send(profile.encode_command(command, self.target_system))

    async def _set_armed(self, armed: bool) -> None:
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[int] = loop.create_future()
        key = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
        self._acks[key] = fut
        try:
            confirmation = 0
            while True:
                # The caller's _bounded() owns the overall timeout; here we only pace retries.
                self._send(profile.encode_arm(armed, confirmation, self.target_system))
                done, _ = await asyncio.wait({fut}, timeout=ARM_RETRY_S)
                if done:
                    break
                confirmation += 1
        finally:
            self._acks.pop(key, None)
        result = fut.result()
        if result != mavlink2.MAV_RESULT_ACCEPTED:
            name = mavlink2.enums["MAV_RESULT"][result].name if result in mavlink2.enums["MAV_RESULT"] else str(result)
            raise CommandRefused(f"{self.url}: vehicle refused to {'arm' if armed else 'disarm'} ({name})")

    def _send(self, msg: Message) -> None:
        if self._endpoint is None:
            raise LinkError(f"{self.url}: not connected")
        self._endpoint.send(msg)

    async def _beat(self) -> None:
        while True:
            self._send(profile.bridge_heartbeat())
            self._send(mavlink2.MAVLink_timesync_message(0, time.monotonic_ns()))
            await asyncio.sleep(HEARTBEAT_PERIOD_S)

    def _timeout_hint(self) -> str:
        """Why a vehicle may not answer: signing (dropped packets say nothing on the wire)."""
        fix = f"give the key: URL option ?{URL_OPTION}=PATH, or {ENV_KEY_FILE} / {ENV_KEY}"
        if self._key is None and self._vehicle_signs:
            return ("; the vehicle signs its messages (MAVLink 2 signing) and we send unsigned ones, "
                    f"which a vehicle that enforces signing drops: {fix}")
        if self._bad_signatures:
            return (f"; {self._bad_signatures} message(s) to us failed MAVLink 2 signing (unsigned, or "
                    "signed with another key): the vehicle's key and ours likely differ"
                    + ("" if self._key is not None else f": {fix}"))
        if not self._heard_vehicle:
            # A vehicle that enforces signing answers only packets signed with its key
            # (sim.vehicle_mavlink does): silence is all a bridge without that key gets.
            if self._key is None:
                return ("; we send unsigned, and a vehicle that enforces MAVLink 2 signing answers only signed "
                        f"packets: if it does, {fix}")
            return ("; we sign (MAVLink 2 signing), and a vehicle that enforces signing with another key "
                    "answers nothing: check that its key and ours match")
        return ""

    # ----- receive path (loop thread, called by MavEndpoint) ------------------------------------
    def _on_bad(self, reason: str) -> None:
        if "signature" in reason:
            self._bad_signatures += 1
        self._count_dropped(reason)

    def _on_message(self, msg: Message) -> None:
        if msg.get_srcSystem() != self.target_system:
            return  # another system on a shared link (a GCS, a camera): not ours to judge
        self._heard_vehicle = True
        if msg._header.incompat_flags & mavlink2.MAVLINK_IFLAG_SIGNED:
            self._vehicle_signs = True
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.type != mavlink2.MAV_TYPE_SUBMARINE:
                return
            self._deliver_heartbeat()
            self._first_heartbeat.set()
        elif kind == "COMMAND_ACK":
            fut = self._acks.get(msg.command)
            if fut is not None and not fut.done():
                fut.set_result(msg.result)
            return
        elif kind == "TIMESYNC":
            if msg.tc1 != 0:  # an answer to our request; ts1 echoes our stamp
                self.timesync_rtt_s = (time.monotonic_ns() - msg.ts1) / 1e9
            return
        status = self._status.feed(msg)
        if status is not None:
            self._deliver_status(status)
            return
        try:
            tel = self._telemetry.feed(msg)
        except LinkError as exc:
            self._count_dropped(str(exc))
            return
        if tel is not None:
            self._deliver_telemetry(tel)


def _url_options(query: str) -> dict[str, str]:
    if not query:
        return {}
    try:
        parsed = parse_qs(query, keep_blank_values=True, strict_parsing=True)
    except ValueError as exc:
        raise LinkConfigError(f"bad mavlink: URL options {query!r}: {exc}") from exc
    unknown = set(parsed) - {URL_OPTION}
    if unknown:
        raise LinkConfigError(f"unknown mavlink: URL option(s) {sorted(unknown)}; known: {URL_OPTION}")
    if any(len(values) != 1 or not values[0] for values in parsed.values()):
        raise LinkConfigError(f"mavlink: URL option {URL_OPTION} needs exactly one value (a path)")
    return {name: values[0] for name, values in parsed.items()}


def _key(given: bytes | str | None, url_file: str | None) -> bytes | None:
    try:
        return resolve_key(given, url_file)
    except LinkConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise LinkConfigError(f"bad MAVLink signing key: {exc}") from exc
