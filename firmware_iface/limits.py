"""Protocol ranges of the MULLAYA interface control document.

These are the ranges the firmware accepts on the wire, not the mechanical limits of a given
vehicle build (the plant's parameter table holds those, and they may be tighter).
"""

from __future__ import annotations

import math

MAX_PROPELLER_RPM: float = 3000.0
"""Highest propeller speed command, rev/min. The ESC is unidirectional: no reverse."""

MAX_FIN_ANGLE_RAD: float = math.radians(30.0)
"""Largest rudder or elevator angle magnitude accepted on the wire, rad."""
