"""The vehicle-side firmware (deadman, arming) and the in-process ``sil:`` link."""

from __future__ import annotations

import asyncio

import pytest

from firmware_iface import ActuatorCommand, CommandRefused, LinkConfigError, open_link
from sim.faults import Fault, FaultSchedule
from sim.firmware import Firmware
from sim.plant import Plant
from sim.sil_link import SilLink


def test_deadman_trips_after_half_a_second_without_commands() -> None:
    fw = Firmware(Plant())
    assert fw.set_armed(True)
    fw.handle_command(ActuatorCommand(2000, 0.1, 0.1))
    fw.step(0.4)
    assert not fw.status().deadman and fw.plant.propeller.command_rpm == 2000
    fw.step(0.2)
    status = fw.status()
    assert status.deadman
    assert fw.plant.propeller.command_rpm == 0 and fw.plant.rudder.command_rad == 0 and fw.plant.elevator.command_rad == 0
    fw.handle_command(ActuatorCommand(1500, 0, 0))
    assert not fw.status().deadman, "a valid command clears it"


def test_commands_while_disarmed_never_move_actuators() -> None:
    fw = Firmware(Plant())
    assert not fw.handle_command(ActuatorCommand(3000, 0.2, 0.2))
    fw.step(2.0)
    assert fw.plant.state.propeller_rpm == 0 and fw.plant.state.rudder_rad == 0
    assert fw.status().rejected_commands == 1


def test_arming_refused_with_a_stuck_actuator() -> None:
    fw = Firmware(Plant(faults=FaultSchedule([Fault("stuck", "rudder")])))
    assert not fw.set_armed(True)
    assert not fw.status().armed


def test_sil_url_resolves_through_the_registry() -> None:
    link = open_link("sil:?seed=4&rate=5&noise=0.001")
    assert isinstance(link, SilLink) and link.rate_hz == 5 and link.clock.virtual
    with pytest.raises(LinkConfigError):
        open_link("sil:?colour=blue")
    with pytest.raises(LinkConfigError):
        open_link("sil:?fault=boil:depth")
    with pytest.raises(LinkConfigError, match="unknown link scheme"):
        open_link("smoke:signals")


def test_sil_link_virtual_time_runs_faster_than_real_time() -> None:
    async def dive() -> tuple[float, int, float]:
        loop = asyncio.get_running_loop()
        link = open_link("sil:?rate=10")
        received = 0
        async with link:
            await link.arm()
            start_wall, t = loop.time(), link.clock.now()
            for _ in range(600):
                await link.send_command(ActuatorCommand(3000, 0, 0))
                t += 0.1
                await link.clock.sleep_until(t)
                received += 1
            wall = loop.time() - start_wall
            assert link.latest_telemetry is not None
            return link.latest_telemetry.u_m_s, link.health().rx_count, wall

    u, rx, wall = asyncio.run(dive())
    assert u > 1.0, "60 s at full rpm"
    assert rx >= 3 * 600, "heartbeat, status and telemetry every tick"
    assert wall < 30.0, "virtual time: 60 s of dive in well under real time"


def test_sil_link_arm_refusal_is_a_command_refused() -> None:
    async def go() -> None:
        link = SilLink(plant=Plant(faults=FaultSchedule([Fault("stuck", "propeller")])))
        async with link:
            with pytest.raises(CommandRefused):
                await link.arm()

    asyncio.run(go())


def test_sil_link_realtime_mode_streams_telemetry() -> None:
    async def go() -> int:
        link = open_link("sil:?realtime=1&rate=50&speed=5")
        async with link:
            count = 0
            async for _ in link.telemetry(timeout=1.0):
                count += 1
                if count == 20:
                    break
            return count

    assert asyncio.run(go()) == 20
