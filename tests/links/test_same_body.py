"""One test body over every transport: connect, arm, command, telemetry responds, deadman, disarm.

Over MAVLink and CAN the real plant runs behind a real vehicle server on loopback (UDP on
127.0.0.1, python-can ``virtual``); over ``sil:`` it runs in-process on a virtual clock. The body
only uses the public Link API and ``link.clock``, so it is the same for all three.
"""

from __future__ import annotations

from firmware_iface import ActuatorCommand, Link, Telemetry
from tests.links.conftest import connected, run


async def _drive(link: Link, command: ActuatorCommand, duration_s: float, period_s: float = 0.05) -> None:
    """Send ``command`` every ``period_s`` s of link time for ``duration_s`` s."""
    clock = link.clock
    t = clock.now()
    end = t + duration_s
    while t < end:
        await link.send_command(command)
        t += period_s
        await clock.sleep_until(t)


async def _settle(link: Link, duration_s: float) -> Telemetry:
    await link.clock.sleep_until(link.clock.now() + duration_s)
    tel = link.latest_telemetry
    assert tel is not None, "no telemetry"
    return tel


def test_arm_command_telemetry_deadman_disarm(transport: str) -> None:
    async def body() -> None:
        async with connected(transport) as h:
            link = h.link
            first = await _settle(link, 0.2)
            assert link.status is not None and not link.status.armed
            assert link.health().connected and link.health().heartbeat_age_s is not None

            await link.arm(timeout=3.0)
            assert link.status is not None and link.status.armed

            await _drive(link, ActuatorCommand(2500.0, 0.0, 0.0), duration_s=2.0)
            await _settle(link, 0.05)  # less than the deadman: lets the last status arrive
            driven = link.latest_telemetry
            assert driven is not None and driven.time_s > first.time_s
            assert driven.propeller_rpm is not None and driven.propeller_rpm > 1000.0
            assert driven.u_m_s is not None and first.u_m_s is not None
            assert driven.u_m_s > first.u_m_s + 0.15, "surge speed must rise with propeller RPM"
            assert link.status is not None and not link.status.deadman

            # Stop commanding: after the 0.5 s deadman the vehicle goes neutral and says so.
            stopped = await _settle(link, 1.0)
            assert link.status is not None and link.status.deadman
            assert stopped.propeller_rpm is not None and stopped.propeller_rpm < driven.propeller_rpm

            await link.disarm(timeout=3.0)
            assert link.status is not None and not link.status.armed
            applied = h.firmware.applied_commands
            rejected = h.firmware.rejected_commands
            await link.send_command(ActuatorCommand(3000.0, 0.1, 0.1))
            await _settle(link, 0.3)
            assert h.firmware.applied_commands == applied, "a disarmed vehicle applies no command"
            assert h.firmware.rejected_commands == rejected + 1
            health = link.health()
            assert health.rx_rates_hz.get("telemetry", 0.0) > 0.0
            assert health.tx_count > 10

    run(body(), timeout=25.0)


def test_telemetry_stream_and_close(transport: str) -> None:
    async def body() -> None:
        async with connected(transport) as h:
            link = h.link
            stamps = []
            if link.clock.virtual:
                # On a virtual clock time moves only when asked: advance it while streaming.
                async def advance() -> None:
                    await link.clock.sleep_until(link.clock.now() + 1.0)

                import asyncio

                stream = link.telemetry(timeout=2.0)
                advancer = asyncio.create_task(advance())
                async for tel in stream:
                    stamps.append(tel.time_s)
                    if len(stamps) == 5:
                        break
                await advancer
            else:
                async for tel in link.telemetry(timeout=2.0):
                    stamps.append(tel.time_s)
                    if len(stamps) == 5:
                        break
            assert stamps == sorted(stamps) and len(stamps) == 5
        assert not link.health().connected
        await link.close()  # idempotent

    run(body(), timeout=15.0)
