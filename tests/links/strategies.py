"""Hypothesis strategies for link messages."""

from __future__ import annotations

import math

from hypothesis import strategies as st

from firmware_iface import ActuatorCommand, Telemetry
from firmware_iface.limits import MAX_FIN_ANGLE_RAD, MAX_PROPELLER_RPM
from firmware_iface.messages import TELEMETRY_FIELDS

_ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True, width=32)


def reading(lo: float, hi: float, *, special: bool = True) -> st.SearchStrategy[float | None]:
    """None (no reading), a finite value in [lo, hi], or (when ``special``) NaN / +-inf."""
    options = [st.none(), st.floats(lo, hi, allow_nan=False, allow_infinity=False)]
    if special:
        options.append(st.sampled_from([math.nan, math.inf, -math.inf]))
    return st.one_of(*options)


# Ranges that fit every wire codec (the CAN signals are the tighter ones).
FIELD_RANGES: dict[str, tuple[float, float]] = {
    "depth_m": (-1.0, 800.0),
    "roll_rad": (-math.pi, math.pi), "pitch_rad": (-1.5, 1.5), "yaw_rad": (-math.pi, math.pi),
    "p_rad_s": (-3.0, 3.0), "q_rad_s": (-3.0, 3.0), "r_rad_s": (-3.0, 3.0),
    "u_m_s": (-3.0, 3.0), "v_m_s": (-3.0, 3.0), "w_m_s": (-3.0, 3.0),
    "north_m": (-8000.0, 8000.0), "east_m": (-8000.0, 8000.0),
    "propeller_rpm": (0.0, 3000.0), "rudder_rad": (-0.6, 0.6), "elevator_rad": (-0.6, 0.6),
}


@st.composite
def telemetry(draw: st.DrawFn, special: bool = True) -> Telemetry:
    """Any Telemetry the wire codecs promise to carry: each field None, in range, NaN or +-inf."""
    time_s = draw(st.floats(0.0, 1e6, allow_nan=False))
    values = {name: draw(reading(*FIELD_RANGES[name], special=special)) for name in TELEMETRY_FIELDS[1:]}
    return Telemetry(time_s, **values)


commands = st.builds(
    ActuatorCommand,
    st.floats(0.0, MAX_PROPELLER_RPM),
    st.floats(-MAX_FIN_ANGLE_RAD, MAX_FIN_ANGLE_RAD),
    st.floats(-MAX_FIN_ANGLE_RAD, MAX_FIN_ANGLE_RAD),
    st.floats(0.0, 1e6),
)


def same_reading(a: float | None, b: float | None, tol: float) -> bool:
    """Equal within ``tol`` (absolute), NaN equal to NaN, None only equal to None."""
    if a is None or b is None:
        return a is None and b is None
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= tol
