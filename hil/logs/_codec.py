"""JSON encoding of log payloads and metadata; the only module that knows the bytes on the wire."""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import pathlib
from collections.abc import Mapping
from typing import Any

from hil.logs.schemas import NON_FINITE_STRINGS

_NS_PER_S = 1_000_000_000

_dumps_strict = json.JSONEncoder(separators=(",", ":"), allow_nan=False).encode


def to_jsonable(value: Any, strict: bool = True) -> Any:
    """Plain JSON types from numpy scalars/arrays, dataclasses, enums, paths, tuples and sets.

    Raises:
        TypeError: a value has no JSON form and ``strict`` (else it becomes its ``repr``).
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if math.isfinite(value):
            return value
        return "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v, strict) for k, v in value.items()}
    if isinstance(value, (list, tuple, set, frozenset)):
        return [to_jsonable(v, strict) for v in value]
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: to_jsonable(getattr(value, f.name), strict) for f in dataclasses.fields(value)}
    if isinstance(value, enum.Enum):
        return to_jsonable(value.value, strict)
    if isinstance(value, pathlib.PurePath):
        return str(value)
    # numpy without importing it: scalars have .item(), arrays .tolist().
    if hasattr(value, "tolist"):
        return to_jsonable(value.tolist(), strict)
    if hasattr(value, "item"):
        return to_jsonable(value.item(), strict)
    if not strict:
        return repr(value)
    raise TypeError(f"cannot log a value of type {type(value).__name__}: {value!r}")


def dumps(payload: Mapping[str, Any]) -> bytes:
    """Compact strict JSON; non-finite floats become ``"NaN"``/``"Infinity"``/``"-Infinity"``,
    numpy values plain numbers, and an object with no JSON form its ``repr`` (a message is
    logged inside the control loop: a stray type must not stop the dive)."""
    try:
        # Fast path: the payload is made of plain finite floats, which is nearly always true.
        return _dumps_strict(payload).encode()
    except (ValueError, TypeError):
        return _dumps_strict(to_jsonable(payload, strict=False)).encode()


def decode_number(value: Any) -> float:
    """A float from a logged reading: null -> NaN, the non-finite tokens -> their floats."""
    if value is None:
        return math.nan
    if isinstance(value, str):
        return NON_FINITE_STRINGS.get(value, math.nan)
    return float(value)


def decode_value(value: Any) -> Any:
    """Undo the non-finite encoding of one value (recursively in lists and objects)."""
    if isinstance(value, str) and value in NON_FINITE_STRINGS:
        return NON_FINITE_STRINGS[value]
    if isinstance(value, list):
        return [decode_value(v) for v in value]
    if isinstance(value, dict):
        return {k: decode_value(v) for k, v in value.items()}
    return value


def time_ns(t_s: float) -> int:
    """Episode time, s -> MCAP log time, ns (rounded to the nearest ns).

    Raises:
        ValueError: ``t_s`` is negative or not finite (MCAP times are unsigned).
    """
    t = float(t_s)
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"log time must be a finite, non-negative number of seconds, got {t_s!r}")
    return round(t * _NS_PER_S)


def ns_to_s(ns: int) -> float:
    """MCAP log time, ns -> s."""
    return ns / _NS_PER_S


def foxglove_time(ns: int) -> dict[str, int]:
    """A Foxglove ``time`` object from a time in ns."""
    sec, nsec = divmod(ns, _NS_PER_S)
    return {"sec": sec, "nsec": nsec}


def encode_metadata(values: Mapping[str, Any]) -> dict[str, str]:
    """MCAP metadata (str -> str) from a dict: every value JSON-encoded, so types round-trip.

    Raises:
        TypeError: a value has no JSON form.
    """
    return {str(key): _dumps_strict(to_jsonable(value)) for key, value in values.items()}


def decode_metadata(record: Mapping[str, str]) -> dict[str, Any]:
    """The inverse of :func:`encode_metadata`; a value that is not JSON is kept as its string
    (a file written by another tool)."""
    out: dict[str, Any] = {}
    for key, text in record.items():
        try:
            out[key] = decode_value(json.loads(text))
        except ValueError:
            out[key] = text
    return out


def euler_to_quaternion(phi: float, theta: float, psi: float) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of the ZYX Euler angles roll phi, pitch theta, yaw psi, rad.

    The rotation is body -> NED, R = Rz(psi) Ry(theta) Rx(phi) (Fossen 2011, eq. 2.18).
    """
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    )


def quaternion_to_euler(x: Any, y: Any, z: Any, w: Any) -> tuple[Any, Any, Any]:
    """ZYX Euler angles (phi, theta, psi), rad, of quaternions; works on floats and numpy arrays."""
    import numpy as np

    phi = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    theta = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    psi = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return phi, theta, psi
