"""Child process of the SIGKILL test: writes an episode log in a loop until it is killed.

Usage: python kill_target.py OUT.mcap FLUSH_EVERY. After every ``FLUSH_EVERY`` ticks it calls
``flush()`` and prints ``flushed <ticks written>`` so the parent knows what must survive.
"""

from __future__ import annotations

import sys

from firmware_iface.messages import ActuatorCommand, Telemetry
from hil.logs import EpisodeLogWriter

MAX_TICKS = 2_000_000  # a bound, should the parent die before killing us


def main() -> None:
    path, flush_every = sys.argv[1], int(sys.argv[2])
    with EpisodeLogWriter(path, {"scenario": "kill_test", "seed": 7}) as log:
        for i in range(MAX_TICKS):
            t = i * 0.1
            log.telemetry_raw(t, Telemetry(time_s=t, depth_m=0.001 * i, yaw_rad=0.1))
            log.telemetry_filtered(t, {k: float(i) for k in ("x", "y", "z", "phi", "theta", "psi",
                                                              "u", "v", "w", "p", "q", "r")})
            log.command_applied(t, ActuatorCommand(1000.0, 0.0, 0.0, t))
            log.pose(t, i, 0.0, 0.001 * i, 0.0, 0.0, 0.1)
            if (i + 1) % flush_every == 0:
                log.flush()
                print(f"flushed {i + 1}", flush=True)
        log.set_results({"never": "reached"})


if __name__ == "__main__":
    main()
