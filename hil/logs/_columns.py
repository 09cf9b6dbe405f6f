"""Lists of decoded JSON messages -> dicts of numpy columns (what the learning code wants).

Built column by column with numpy's own conversions (``None`` -> NaN and ``"NaN"``/
``"Infinity"`` strings -> floats are numpy's behaviour for ``dtype=float64``): reading speed
matters when training sets are built from many episodes.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from hil.logs.schemas import NON_FINITE_STRINGS

Columns = dict[str, np.ndarray]
"""Column name -> array of one value per message; ``"t_s"`` is the log time in s."""

_NUMERIC = {float, int, type(None)}


def column(values: Sequence[Any]) -> np.ndarray:
    """One column from raw JSON values, typed by what it holds.

    Integers only -> int64; numbers with ``null`` or the non-finite tokens -> float64 (NaN for
    ``null``); booleans only -> bool; equal-length lists of numbers -> 2-D float64; anything
    else (text, mixed) -> object.
    """
    types = set(map(type, values))
    if types == {int}:
        return np.array(values, dtype=np.int64)
    if types <= _NUMERIC or (types <= _NUMERIC | {str} and _tokens_only(values)):
        return np.array(values, dtype=np.float64)
    if types == {bool}:
        return np.array(values, dtype=bool)
    if types == {list}:
        try:
            arr = np.array(values, dtype=np.float64)
        except (ValueError, TypeError):
            arr = None
        if arr is not None and arr.ndim == 2:
            return arr
    out = np.empty(len(values), dtype=object)
    out[:] = list(values)
    return out


def _tokens_only(values: Sequence[Any]) -> bool:
    return all(v in NON_FINITE_STRINGS for v in values if v.__class__ is str)


def numeric_columns(times_s: np.ndarray, payloads: Sequence[Mapping[str, Any]], keys: Iterable[str]) -> Columns:
    """Fixed float columns (a missing key or ``null`` -> NaN), plus ``t_s``."""
    cols: Columns = {"t_s": times_s}
    for key in keys:
        values = [p.get(key) for p in payloads]
        try:
            cols[key] = np.array(values, dtype=np.float64)
        except (ValueError, TypeError):
            cols[key] = np.array([_number(v) for v in values], dtype=np.float64)
    return cols


def _number(v: Any) -> float:
    if isinstance(v, str):
        return NON_FINITE_STRINGS.get(v, np.nan)
    try:
        return float(v)
    except (TypeError, ValueError):
        return np.nan


def free_columns(times_s: np.ndarray, payloads: Sequence[Mapping[str, Any]], first: Sequence[str] = ()) -> Columns:
    """Columns for free-form payloads: the union of their keys, ``first`` keys first; nested
    objects become dotted keys (``rx_rates_hz.telemetry``). A key missing from some messages
    reads as ``None`` there, so a numeric column gets NaN."""
    cols: Columns = {"t_s": times_s}
    _add_columns(cols, payloads, "", first)
    return cols


def _add_columns(cols: Columns, payloads: Sequence[Mapping[str, Any]], prefix: str, first: Sequence[str] = ()) -> None:
    keys: dict[str, None] = dict.fromkeys(first)
    for p in payloads:
        if p.keys() != keys.keys():  # the common case, every message with the same keys, is cheap
            keys.update(dict.fromkeys(p))
    for key in keys:
        values = [p.get(key) if p.__class__ is dict else None for p in payloads]
        if any(v.__class__ is dict for v in values):
            _add_columns(cols, [v if v.__class__ is dict else {} for v in values], f"{prefix}{key}.")
        else:
            cols[f"{prefix}{key}"] = column(values)


def empty_like(keys: Iterable[str]) -> Columns:
    """Empty float columns (a topic with no messages)."""
    return {"t_s": np.empty(0), **{k: np.empty(0) for k in keys}}
