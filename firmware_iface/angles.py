"""The one angle wrap of the project: every heading, yaw and angle error is wrapped here."""

from __future__ import annotations

import math
from typing import TypeVar, overload

import numpy as np
from numpy.typing import NDArray

TAU = 2.0 * math.pi

A = TypeVar("A", float, NDArray[np.float64])


@overload
def wrap_angle(angle: float) -> float: ...
@overload
def wrap_angle(angle: NDArray[np.float64]) -> NDArray[np.float64]: ...
def wrap_angle(angle):  # type: ignore[no-untyped-def]
    """The smallest signed angle equal to ``angle`` modulo 2 pi, rad, in (-pi, pi] (Fossen's ``ssa``).

    Exact for angles already in range (the IEEE remainder), element-wise for an array.
    """
    if np.ndim(angle) == 0:
        wrapped = math.remainder(float(angle), TAU)  # in [-pi, pi]
        return math.pi if wrapped == -math.pi else wrapped
    a = np.asarray(angle, dtype=float)
    wrapped = a - TAU * np.round(a / TAU)
    return np.where(wrapped <= -math.pi, wrapped + TAU, wrapped)
