"""The ``sil:`` transport: the SIL plant in-process, behind the same :class:`Link` as the vehicle.

URL forms: ``sil:`` or ``sil:?seed=3&rate=10&noise=0.005&realtime=1&speed=4&fault=nan:depth@10``.
Keyword options given to :func:`firmware_iface.open_link` win over the URL's. With
``realtime=False`` (the default) the link's clock is virtual: ``await link.clock.sleep_until(t)``
advances the plant to ``t`` and returns at once, so a control loop runs as fast as the CPU allows
and still sees telemetry at the vehicle's rate.
"""

from __future__ import annotations

import asyncio
import math
from urllib.parse import parse_qs

from firmware_iface.clock import MonotonicClock
from firmware_iface.errors import CommandRefused, LinkConfigError
from firmware_iface.link import Link
from firmware_iface.messages import ActuatorCommand
from sim.errors import SimError
from sim.faults import FaultSchedule
from sim.firmware import Firmware
from sim.plant import Plant
from sim.sensors import SensorConfig

DEFAULT_RATE_HZ = 10.0


class VirtualClock:
    """Plant time; sleeping advances the plant, emitting telemetry at the vehicle's rate."""

    virtual = True

    def __init__(self, link: "SilLink") -> None:
        self._link = link

    def now(self) -> float:
        """Plant time, s."""
        return self._link.firmware.time_s

    async def sleep_until(self, t: float) -> None:
        """Advance the plant to time ``t`` (s), then yield once to the event loop."""
        link = self._link
        period = 1.0 / link.rate_hz
        while self.now() < t - 1e-9:
            next_tick = (math.floor(self.now() / period + 1e-6) + 1) * period
            link.firmware.step(min(next_tick, t) - self.now())
            if self.now() >= next_tick - 1e-9:
                link._publish()
        await asyncio.sleep(0)


def _url_options(url: str) -> dict[str, object]:
    rest = url.split(":", 1)[1] if ":" in url else ""
    rest = rest.lstrip("/")
    if rest.startswith("?"):
        rest = rest[1:]
    elif rest:
        raise LinkConfigError(f"{url!r}: sil options go after '?', e.g. 'sil:?seed=3&rate=10'")
    options: dict[str, object] = {}
    try:
        for key, values in parse_qs(rest, strict_parsing=bool(rest)).items():
            if key == "fault":
                options["faults"] = FaultSchedule.parse(values)
            elif key in ("seed",):
                options[key] = int(values[-1])
            elif key in ("rate", "noise", "speed", "dt"):
                options[{"rate": "rate_hz"}.get(key, key)] = float(values[-1])
            elif key == "realtime":
                options[key] = values[-1].lower() in ("1", "true", "yes")
            else:
                raise LinkConfigError(f"{url!r}: unknown sil option {key!r}")
    except (ValueError, SimError) as exc:
        raise LinkConfigError(f"{url!r}: bad sil option: {exc}") from exc
    return options


class SilLink(Link):
    """The in-process SIL plant as a link.

    Args:
        url: ``sil:`` URL (options after ``?``).
        plant: a ready plant (built from the other options when None).
        seed, noise, dt, faults: plant settings used when ``plant`` is None (``noise`` is the
            variance on every sensor, as in the paper).
        rate_hz: telemetry rate, Hz.
        realtime: run on the wall clock (``speed`` times faster) instead of virtual time.
        deadman_s: the firmware's deadman timeout, s.
    """

    def __init__(
        self,
        url: str = "sil:",
        *,
        plant: Plant | None = None,
        seed: int = 0,
        noise: float = 0.0,
        dt: float | None = None,
        faults: FaultSchedule | None = None,
        rate_hz: float = DEFAULT_RATE_HZ,
        realtime: bool = False,
        speed: float = 1.0,
        deadman_s: float = 0.5,
    ) -> None:
        url_opts = _url_options(url)
        seed = int(url_opts.get("seed", seed))  # type: ignore[arg-type]
        noise = float(url_opts.get("noise", noise))  # type: ignore[arg-type]
        rate_hz = float(url_opts.get("rate_hz", rate_hz))  # type: ignore[arg-type]
        realtime = bool(url_opts.get("realtime", realtime))
        speed = float(url_opts.get("speed", speed))  # type: ignore[arg-type]
        faults = url_opts.get("faults", faults)  # type: ignore[assignment]
        dt = url_opts.get("dt", dt)  # type: ignore[assignment]
        if not (math.isfinite(rate_hz) and 0.1 <= rate_hz <= 1000):
            raise LinkConfigError(f"sil telemetry rate must be 0.1..1000 Hz, got {rate_hz}")
        if not (math.isfinite(speed) and speed > 0):
            raise LinkConfigError(f"sil speed factor must be positive, got {speed}")
        if plant is None:
            try:
                kwargs: dict[str, object] = {"sensors": SensorConfig.uniform(noise), "faults": faults, "seed": seed}
                if dt is not None:
                    kwargs["dt"] = dt
                plant = Plant(**kwargs)  # type: ignore[arg-type]
            except SimError as exc:
                raise LinkConfigError(f"{url!r}: {exc}") from exc
        try:
            self.firmware = Firmware(plant, deadman_s=deadman_s)
        except SimError as exc:
            raise LinkConfigError(f"{url!r}: {exc}") from exc
        self.rate_hz = rate_hz
        self.realtime = realtime
        self.speed = speed
        self._runner: asyncio.Task[None] | None = None
        super().__init__(url, clock=MonotonicClock() if realtime else VirtualClock(self))

    @property
    def plant(self) -> Plant:
        """The plant behind the link (for ground truth in tests and reviews)."""
        return self.firmware.plant

    def _publish(self) -> None:
        self._deliver_heartbeat()
        self._deliver_status(self.firmware.status())
        telemetry = self.firmware.telemetry()
        if telemetry is not None:
            self._deliver_telemetry(telemetry)

    async def _run_realtime(self) -> None:
        loop = asyncio.get_running_loop()
        period = 1.0 / self.rate_hz
        start = loop.time()
        ticks = 0
        while True:
            ticks += 1
            await asyncio.sleep(max(0.0, start + ticks * period / self.speed - loop.time()))
            self.firmware.step(period)
            self._publish()

    async def _connect(self) -> None:
        self._publish()
        if self.realtime:
            self._runner = asyncio.get_running_loop().create_task(self._run_realtime(), name="sil-plant")

    async def _close(self) -> None:
        if self._runner is not None:
            self._runner.cancel()
            try:
                await self._runner
            except asyncio.CancelledError:
                # Only our own task's cancellation lands here; a cancelled close() re-raises below.
                if asyncio.current_task() is not None and asyncio.current_task().cancelling():  # type: ignore[union-attr]
                    raise
            self._runner = None

    async def _send_command(self, command: ActuatorCommand) -> None:
        self.firmware.handle_command(command)

    async def _set_armed(self, armed: bool) -> None:
        if not self.firmware.set_armed(armed):
            raise CommandRefused(f"{self.url}: the vehicle refused to {'arm' if armed else 'disarm'}")
        self._deliver_status(self.firmware.status())
