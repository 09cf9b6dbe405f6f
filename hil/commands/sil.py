"""``hil sil``: the SIL plant on the wire, in its own process, in real time (or ``--speed`` faster).

Example: ``hil sil --mavlink udpin:127.0.0.1:14550`` then ``mavproxy.py --master=udpout:127.0.0.1:14550``,
or ``hil sil --mavlink udpout:127.0.0.1:14550`` for a ground station listening with ``udpin``.
"""

from __future__ import annotations

import asyncio
import signal

import click

from firmware_iface.vehicle import VehicleLoop
from hil.commands.compose import build_plant
from sim.firmware import DEADMAN_S, Firmware


@click.command("sil")
@click.option("--mavlink", "mavlink_device", metavar="CONN",
              help="Serve MAVLink on this pymavlink connection string, e.g. udpin:127.0.0.1:14550.")
@click.option("--can", "can_bus", metavar="IFACE:CHANNEL",
              help="Serve CAN on this python-can bus, e.g. udp_multicast:239.74.163.2 (private netns only).")
@click.option("--speed", type=float, default=1.0, show_default=True, help="Plant seconds per wall second.")
@click.option("--duration", type=float, default=None,
              help="Stop after this many wall seconds (default: run until interrupted).")
@click.option("--fault", "faults", multiple=True, metavar="SPEC",
              help="Inject a fault, e.g. dropout:telemetry@30, delay:telemetry=0.8, nan:depth@10-20 (repeatable).")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every random stream.")
@click.option("--noise", type=float, default=0.0, show_default=True, help="Sensor noise variance on every sensor.")
@click.option("--depth", type=float, default=0.0, show_default=True, help="Start depth, m.")
@click.option("--signing-key", default=None, metavar="PASSPHRASE",
              help="MAVLink 2 signing passphrase (SHA-256 -> key); unsigned or wrongly signed messages are rejected.")
@click.option("--deadman", type=float, default=DEADMAN_S, show_default=True, help="Vehicle deadman timeout, s.")
@click.option("--reply-on-command", is_flag=True, help="Also send a telemetry snapshot after each accepted command.")
def sil_command(mavlink_device: str | None, can_bus: str | None, speed: float, duration: float | None,
                faults: tuple[str, ...], seed: int, noise: float, depth: float, signing_key: str | None,
                deadman: float, reply_on_command: bool) -> None:
    """Run the SIL plant as a vehicle on MAVLink or CAN."""
    if (mavlink_device is None) == (can_bus is None):
        raise click.UsageError("give exactly one of --mavlink CONN or --can IFACE:CHANNEL")
    if signing_key is not None and mavlink_device is None:
        raise click.UsageError("--signing-key applies to --mavlink only")
    plant = build_plant(noise=noise, faults=faults, seed=seed, eta=[0.0, 0.0, depth, 0.0, 0.0, 0.0])
    firmware = Firmware(plant, deadman_s=deadman)
    server: VehicleLoop
    if mavlink_device is not None:
        from sim.vehicle_mavlink import MavlinkVehicle

        server = MavlinkVehicle(firmware, mavlink_device, speed=speed, signing_key=signing_key,
                                reply_on_command=reply_on_command)
        where = f"MAVLink {mavlink_device}"
    else:
        from sim.vehicle_can import CanVehicle

        assert can_bus is not None
        server = CanVehicle(firmware, can_bus, speed=speed, reply_on_command=reply_on_command)
        where = f"CAN {can_bus}"
    asyncio.run(_serve(server, where, duration))


async def _serve(server: VehicleLoop, where: str, duration: float | None) -> None:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    async with server:
        port = getattr(server, "local_port", None)
        click.echo(f"hil sil: vehicle on {where}" + (f" (port {port})" if port else "")
                   + f", speed x{server.speed:g}", err=True)
        serve = asyncio.create_task(server.serve(duration))
        stopper = asyncio.create_task(stop.wait())
        try:
            done, _ = await asyncio.wait({serve, stopper}, return_when=asyncio.FIRST_COMPLETED)
        finally:
            for task in (serve, stopper):
                task.cancel()
            await asyncio.wait({serve, stopper})
        if serve in done:
            serve.result()
    click.echo(f"hil sil: stopped at plant time {server.firmware.time_s:.2f} s", err=True)
