"""CSV export of an episode's telemetry."""

from __future__ import annotations

import csv
import math
import pathlib

import numpy as np

from firmware_iface.messages import TELEMETRY_FIELDS
from hil.logs.reader import EpisodeLog


def csv_columns(log: EpisodeLog) -> list[str]:
    """Header of :func:`write_csv`: ``t_s``, every ``Telemetry`` field, then ``nav_<key>`` for
    each numeric filtered-telemetry column (2-D ones as ``nav_<key>_<i>``)."""
    return ["t_s", *TELEMETRY_FIELDS, *(name for name, _ in _nav_columns(log))]


def write_csv(log: EpisodeLog, path: str | pathlib.Path) -> list[str]:
    """Write one row per raw telemetry message.

    Filtered telemetry is joined by zero-order hold: each row carries the latest filter output
    at or before its time (empty before the first). Missing readings and NaN are empty cells
    (the reader does not tell them apart either); infinities are written as ``inf``/``-inf``.

    Returns:
        The header written.
    """
    raw = log.telemetry_raw
    nav = _nav_columns(log)
    t_nav = log.telemetry_filtered["t_s"]
    idx = np.searchsorted(t_nav, raw["t_s"], side="right") - 1 if t_nav.size else np.full(raw["t_s"].shape, -1)
    header = csv_columns(log)
    with open(path, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for row, t in enumerate(raw["t_s"]):
            cells = [_cell(t)] + [_cell(raw[name][row]) for name in TELEMETRY_FIELDS]
            j = int(idx[row])
            cells += [_cell(values[j]) if j >= 0 else "" for _, values in nav]
            writer.writerow(cells)
    return header


def _nav_columns(log: EpisodeLog) -> list[tuple[str, np.ndarray]]:
    out = []
    for key, values in log.telemetry_filtered.items():
        if key == "t_s" or values.dtype.kind not in "fiub":
            continue
        if values.ndim == 1:
            out.append((f"nav_{key}", values))
        elif values.ndim == 2:
            out += [(f"nav_{key}_{i}", values[:, i]) for i in range(values.shape[1])]
    return out


def _cell(value: float) -> str:
    v = float(value)
    if math.isnan(v):
        return ""  # the reader maps "no reading" and NaN to NaN alike; an empty cell reads best
    return repr(v)
