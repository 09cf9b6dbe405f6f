"""Where path's cruise is decided: the hull with its elevator pinned at the nose-up limit.

At the path's 0.94 m/s the LOS-PID holds the elevator at its limit for the whole dive after the
first seconds (docs/learning.md, "What is left is below the path"), so its pitch and depth are
flown by the propeller alone. This flies the noise-free SIL plant open loop from that cruise
(u = 0.94 m/s, pitched nose-down, level, rudder centred) at one fixed propeller speed after another
and prints where the pitch, the surge and the depth go:

    python benchmarks/bench_pinned_elevator.py                        # 1700-1850 rpm
    python benchmarks/bench_pinned_elevator.py --rpm 1760 1775 1790 --seconds 60
"""

from __future__ import annotations

import argparse
import math

from firmware_iface.messages import ActuatorCommand
from sim.plant import Plant


def fly(rpm: float, *, seconds: int, every: int, u0: float, theta0_deg: float, elevator_rad: float) -> str:
    """One open-loop run: 'time: pitch deg / u m/s / depth m' every ``every`` s."""
    plant = Plant()
    plant.reset(eta=[0.0, 0.0, 5.0, 0.0, math.radians(theta0_deg), 0.0], nu=[u0, 0.0, 0.0, 0.0, 0.0, 0.0])
    plant.apply(ActuatorCommand(rpm, 0.0, elevator_rad, 0.0))
    cells = []
    for k in range(1, seconds + 1):
        plant.advance(1.0)
        if k % every == 0:
            st = plant.state
            cells.append(f"{k:3d}s {math.degrees(st.eta[4]):+6.1f} / {st.nu[0]:.2f} / {st.eta[2]:5.2f}")
    return "  ".join(cells)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rpm", type=float, nargs="+", default=[1700, 1750, 1775, 1790, 1800, 1850])
    ap.add_argument("--seconds", type=int, default=60)
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--u0", type=float, default=0.94, help="starting surge, m/s")
    ap.add_argument("--theta0-deg", type=float, default=-6.0, help="starting pitch, deg (the LOS-PID's cruise)")
    ap.add_argument("--elevator-deg", type=float, default=-15.0, help="the pinned elevator, deg (nose-up limit)")
    args = ap.parse_args()
    print(f"open loop from u {args.u0} m/s, pitch {args.theta0_deg} deg, elevator {args.elevator_deg} deg; "
          "each cell: time, pitch deg / surge m/s / depth m")
    for rpm in args.rpm:
        print(f"{rpm:6.0f} rpm  " + fly(rpm, seconds=args.seconds, every=args.every, u0=args.u0,
                                         theta0_deg=args.theta0_deg, elevator_rad=math.radians(args.elevator_deg)))


if __name__ == "__main__":
    main()
