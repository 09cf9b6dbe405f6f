"""The vehicle servers' real-time loop: speed factor, telemetry rate, clean stop."""

from __future__ import annotations

import asyncio

import pytest

from sim.plant import Plant
from tests.links.conftest import SpyFirmware, connected, make_vehicle, run


@pytest.mark.parametrize("kind", ["mavlink", "can"])
def test_speed_factor_and_telemetry_rate(kind: str) -> None:
    async def body() -> None:
        firmware = SpyFirmware(Plant())
        async with connected(kind, firmware=firmware, vehicle_options={"speed": 4.0}) as h:
            t0, plant0, rx0 = asyncio.get_running_loop().time(), firmware.time_s, h.link.health().rx_count
            await asyncio.sleep(1.0)
            wall = asyncio.get_running_loop().time() - t0
            ratio = (firmware.time_s - plant0) / wall
            assert 2.5 < ratio <= 4.2, ratio  # late ticks are dropped, never bunched: at most 4x
            # 20 Hz of plant time at 4x: about 80 snapshots (and a heartbeat or two) per wall second.
            received = h.link.health().rx_count - rx0
            assert 45 < received / wall <= 90, received

    run(body())


def test_stop_is_idempotent_and_serve_reports_failures() -> None:
    async def body() -> None:
        firmware = SpyFirmware(Plant())
        vehicle, _ = make_vehicle("mavlink", firmware)
        with pytest.raises(RuntimeError):
            await vehicle.serve(0.1)
        await vehicle.start()
        await vehicle.serve(0.1)  # runs for 0.1 s and returns
        await vehicle.stop()
        await vehicle.stop()
        assert vehicle.failure is None

    run(body())
