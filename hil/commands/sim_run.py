"""``hil sim``: run the plant open loop with constant commands and write the true state as CSV."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import click

from firmware_iface.messages import ActuatorCommand
from hil.commands.compose import build_plant
from sim.environment import CurrentConfig
from sim.plant import DEFAULT_DT_S

CSV_COLUMNS = ("t", "x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r",
               "propeller_rpm", "rudder_rad", "elevator_rad")
ROW_PERIOD_S = 0.1


@click.command("sim")
@click.option("--rpm", type=float, required=True, help="Propeller speed command, rev/min (0..3000).")
@click.option("--rudder", "rudder_deg", type=float, default=0.0, show_default=True,
              help="Rudder angle, deg (positive turns the nose to port).")
@click.option("--elevator", "elevator_deg", type=float, default=0.0, show_default=True,
              help="Elevator angle, deg (positive pitches the nose down: dives).")
@click.option("--duration", type=float, required=True, help="Simulated time, s.")
@click.option("--depth", type=float, default=0.0, show_default=True, help="Start depth, m.")
@click.option("--speed", type=float, default=0.0, show_default=True, help="Start surge speed, m/s.")
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every random stream.")
@click.option("--noise", type=float, default=0.0, show_default=True, help="Sensor noise variance on every sensor.")
@click.option("--current", nargs=2, type=float, default=(0.0, 0.0), show_default=True,
              metavar="SPEED DIR_DEG", help="Ocean current: speed m/s and direction it flows towards, deg.")
@click.option("--fault", "faults", multiple=True, metavar="SPEC", help="Inject a fault, e.g. stuck:rudder@10 (repeatable).")
@click.option("--params", "params_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Parameter table TOML (the embedded MULLAYA table by default).")
@click.option("--dt", type=float, default=DEFAULT_DT_S, show_default=True, help="RK4 step, s.")
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False, writable=True, path_type=Path), required=True,
              help="Output CSV: one row per 0.1 s of true state (SI units, rad, NED, z down).")
def sim_command(
    rpm: float, rudder_deg: float, elevator_deg: float, duration: float, depth: float, speed: float,
    seed: int, noise: float, current: tuple[float, float], faults: tuple[str, ...],
    params_file: Path | None, dt: float, csv_path: Path,
) -> None:
    """Run the SIL plant open loop with constant commands, starting level and heading north."""
    if not (math.isfinite(duration) and 0.0 < duration <= 24 * 3600):
        raise click.BadParameter("must be a positive number of seconds (at most a day)", param_hint="--duration")
    command = ActuatorCommand(rpm, math.radians(rudder_deg), math.radians(elevator_deg))
    plant = build_plant(noise=noise, faults=faults, seed=seed, eta=[0.0, 0.0, depth, 0.0, 0.0, 0.0],
                        nu=[speed, 0.0, 0.0, 0.0, 0.0, 0.0], params_file=params_file,
                        current=CurrentConfig(current[0], math.radians(current[1])), dt=dt)
    plant.apply(command)
    rows = int(round(duration / ROW_PERIOD_S))
    tmp = csv_path.with_suffix(csv_path.suffix + ".part")
    with tmp.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(CSV_COLUMNS)
        for k in range(rows + 1):
            if k:
                plant.advance(ROW_PERIOD_S)
            s = plant.state
            writer.writerow([f"{s.time_s:.3f}", *(f"{v:.6g}" for v in s.eta), *(f"{v:.6g}" for v in s.nu),
                             f"{s.propeller_rpm:.1f}", f"{s.rudder_rad:.5f}", f"{s.elevator_rad:.5f}"])
    tmp.replace(csv_path)
    click.echo(f"wrote {rows + 1} rows to {csv_path}; final depth {s.eta[2]:.2f} m, surge {s.nu[0]:.3f} m/s")
