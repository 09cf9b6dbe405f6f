"""Helpers for the plant tests: a test-only attitude hold, because MULLAYA is open-loop unstable.

With the paper's coefficients the hull is statically unstable in pitch (the Munk moment Muw) and
directionally unstable in yaw at speed (eigenvalues +0.77 /s and 0.27 +/- 0.38j /s at 1.9 m/s), so
"a straight run" or "a turn at constant depth" needs a loop closed on the true state. This PD hold
is deliberately simple and lives only in the tests.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_iface.messages import ActuatorCommand
from sim.plant import Plant

FIN_LIMIT = math.radians(15.0)


def run_held(
    plant: Plant,
    rpm: float,
    duration_s: float,
    *,
    rudder: float | None = None,
    elevator: float | None = None,
    period_s: float = 0.1,
) -> np.ndarray:
    """Run at ``rpm``; a fin given as None holds pitch 0 / heading 0 by PD on the true state.

    Returns rows [t, x, y, z, phi, theta, psi, u, v, w, p, q, r] every ``period_s``.
    """
    rows = []
    for _ in range(int(round(duration_s / period_s))):
        s = plant.state
        theta, psi = s.eta[4], s.eta[5]
        q, r = s.nu[4], s.nu[5]
        # Positive elevator pitches the nose down, positive rudder turns it to port.
        elev = elevator if elevator is not None else float(np.clip(2.0 * theta + 1.0 * q, -FIN_LIMIT, FIN_LIMIT))
        rud = rudder if rudder is not None else float(np.clip(2.0 * psi + 1.0 * r, -FIN_LIMIT, FIN_LIMIT))
        plant.apply(ActuatorCommand(rpm, rud, elev))
        plant.advance(period_s)
        s = plant.state
        rows.append(np.r_[s.time_s, s.eta, s.nu])
    return np.array(rows)


@pytest.fixture
def plant() -> Plant:
    """A noise-free default plant at 20 m, level, heading north, surging at 0.5 m/s."""
    p = Plant()
    p.reset(eta=[0, 0, 20, 0, 0, 0], nu=[0.5, 0, 0, 0, 0, 0])
    return p
