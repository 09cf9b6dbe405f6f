"""Reading an episode log into numpy columns per topic.

A complete file is read with mcap's seeking reader (summary and chunk index). A file without a
valid footer, that is a dive whose writer was killed, is scanned and recovered in memory, the
file on disk left as it is; the result says ``recovered=True`` and carries the recovery report.
"""

from __future__ import annotations

import io
import json
import os
import pathlib
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from mcap.reader import SeekingReader
from mcap.records import Metadata

from firmware_iface.messages import TELEMETRY_FIELDS
from hil.logs import _codec
from hil.logs._columns import Columns, empty_like, free_columns, numeric_columns
from hil.logs._scan import MAGIC, check_magic, scan
from hil.logs.errors import LogCorrupt, LogFormatError, LogTruncated
from hil.logs.recover import RecoveryReport, read_bytes, recover_to_memory
from hil.logs.schemas import (
    COMMAND_APPLIED,
    COMMAND_KEYS,
    COMMAND_REQUESTED,
    CONTROLLER_INTERNALS,
    EVENTS,
    LINK_HEALTH,
    LOOP_TIMING,
    METADATA_EPISODE,
    METADATA_FORMAT,
    METADATA_RESULTS,
    POSE,
    STATE_KEYS,
    TELEMETRY_FILTERED,
    TELEMETRY_RAW,
    VEHICLE_STATUS,
    LogLevel,
)

_json_decode = json.JSONDecoder().decode
_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc


@dataclass(frozen=True, slots=True)
class Event:
    """One logged event.

    Attributes:
        t_s: episode time, s.
        level: severity.
        name: dotted event name (``envelope.depth_limit``).
        message: the human line.
        values: named values of the event.
    """

    t_s: float
    level: LogLevel
    name: str
    message: str
    values: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class EpisodeLog:
    """An episode read back: one dict of numpy columns per topic, each with ``"t_s"`` (s),
    sorted by time.

    Attributes:
        path: the file read.
        metadata: episode metadata as written at open.
        results: task results written at close (empty after a kill).
        recovered: True if the file had no valid footer and was recovered in memory.
        recovery: the recovery report when ``recovered``.
        telemetry_raw: ``t_s`` plus every ``Telemetry`` field (NaN: no reading).
        telemetry_filtered: ``t_s``, x..r and any extras (lists -> 2-D columns).
        commands_requested, commands_applied: ``t_s``, propeller_rpm, rudder_rad, elevator_rad, time_s.
        events: events in time order.
        controller_internals, loop_timing, link_health: free-form columns (nested keys dotted).
        vehicle_status: ``t_s``, time_s, armed, deadman, rejected_commands, faults (object).
        pose: ``t_s``, x, y, z, qx, qy, qz, qw and phi, theta, psi recomputed from the quaternion.
        message_counts: messages per topic.
        other_topics: messages of topics this reader does not know, as (t_s, payload) lists.
    """

    path: pathlib.Path
    metadata: dict[str, Any]
    results: dict[str, Any]
    recovered: bool
    recovery: RecoveryReport | None
    telemetry_raw: Columns
    telemetry_filtered: Columns
    commands_requested: Columns
    commands_applied: Columns
    events: tuple[Event, ...]
    controller_internals: Columns
    loop_timing: Columns
    link_health: Columns
    vehicle_status: Columns
    pose: Columns
    message_counts: dict[str, int]
    other_topics: dict[str, list[tuple[float, dict[str, Any]]]] = field(default_factory=dict)

    @classmethod
    def open(cls, path: str | os.PathLike[str], *, recover: bool = True) -> "EpisodeLog":
        """Same as :func:`read_episode`."""
        return read_episode(path, recover=recover)

    @property
    def start_s(self) -> float:
        """Time of the first message, s (0 for an empty log)."""
        starts = [c["t_s"][0] for c in self._all_columns() if len(c["t_s"])]
        starts += [self.events[0].t_s] if self.events else []
        return float(min(starts)) if starts else 0.0

    @property
    def end_s(self) -> float:
        """Time of the last message, s (0 for an empty log)."""
        ends = [c["t_s"][-1] for c in self._all_columns() if len(c["t_s"])]
        ends += [self.events[-1].t_s] if self.events else []
        return float(max(ends)) if ends else 0.0

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message, s."""
        return self.end_s - self.start_s

    def _all_columns(self) -> Iterator[Columns]:
        yield from (self.telemetry_raw, self.telemetry_filtered, self.commands_requested,
                    self.commands_applied, self.controller_internals, self.loop_timing,
                    self.link_health, self.vehicle_status, self.pose)


def read_episode(path: str | os.PathLike[str], *, recover: bool = True) -> EpisodeLog:
    """Read an episode log.

    Args:
        path: the ``.mcap`` file.
        recover: recover a file without a valid footer in memory (a killed dive). With False such
            a file raises ``LogTruncated``.

    Raises:
        LogCorrupt: not an MCAP file, or a damaged record in a complete file.
        LogTruncated: no valid footer and ``recover`` is False, or cut before anything usable.
        LogFormatError: a valid MCAP file that is not a MULLAYA episode log.
        LogError: the file cannot be read.
    """
    p = pathlib.Path(path)
    data = read_bytes(p)
    check_magic(data, str(p))
    if _has_valid_footer(data):
        return _read_complete(p, data)
    if not recover:
        raise LogTruncated(f"{p}: no valid MCAP footer (the writer did not finish); recover it first")
    result, report = recover_to_memory(p)
    channels = result.channels
    messages = [(channels[m.channel_id].topic, m.log_time, m.data) for m in result.messages if m.channel_id in channels]
    return _build(p, result.metadata, messages, recovery=report)


def _read_complete(p: pathlib.Path, data: bytes) -> EpisodeLog:
    """A file whose writer finished: the index is checked with mcap's seeking reader, then the
    data section is read with the fast scanner; any damage is an error, not a silent loss."""
    try:
        reader = SeekingReader(io.BytesIO(data), validate_crcs=True)
        summary = reader.get_summary()
        metadata = list(reader.iter_metadata())
    except Exception as exc:  # noqa: BLE001 - mcap raises struct, EOF and its own errors from deep inside
        raise LogCorrupt(f"{p}: damaged MCAP summary or index ({type(exc).__name__}: {exc})") from exc
    result = scan(data, str(p))
    expected = summary.statistics.message_count if summary and summary.statistics else None
    if not result.complete or result.chunks_lost or (expected is not None and expected != len(result.messages)):
        raise LogCorrupt(
            f"{p}: damaged data section ({result.chunks_lost} unreadable chunk(s), "
            f"{len(result.messages)} of {expected} messages readable; {result.stop_reason}); "
            "'hil recover' keeps what is readable"
        )
    channels = result.channels
    messages = [(channels[m.channel_id].topic, m.log_time, m.data) for m in result.messages if m.channel_id in channels]
    return _build(p, metadata, messages, recovery=None)


def _has_valid_footer(data: bytes) -> bool:
    """True when the file ends with a Footer record and the magic (a writer that finished)."""
    if len(data) < 2 * len(MAGIC) + _FOOTER.size or data[-len(MAGIC):] != MAGIC:
        return False
    opcode, length, summary_start, _, _ = _FOOTER.unpack_from(data, len(data) - len(MAGIC) - _FOOTER.size)
    return opcode == 0x02 and length == _FOOTER.size - 9 and summary_start < len(data)


def _build(
    path: pathlib.Path,
    metadata_records: Iterable[Metadata],
    messages: list[tuple[str, int, bytes]],
    *,
    recovery: RecoveryReport | None,
) -> EpisodeLog:
    meta = {r.name: r.metadata for r in metadata_records}
    if METADATA_EPISODE not in meta:
        raise LogFormatError(f"{path}: an MCAP file, but not a MULLAYA episode log (no '{METADATA_EPISODE}' metadata)")
    if METADATA_FORMAT in meta and meta[METADATA_FORMAT].get("format_version", "1") != "1":
        raise LogFormatError(f"{path}: episode log format {meta[METADATA_FORMAT].get('format_version')} is not supported")

    by_topic: dict[str, list[tuple[int, bytes]]] = {}
    for topic, ns, raw in messages:
        by_topic.setdefault(topic, []).append((ns, raw))
    decoded: dict[str, tuple[np.ndarray, list[dict[str, Any]]]] = {}
    for topic, items in by_topic.items():
        items.sort(key=lambda item: item[0])  # stable: equal times keep file order
        try:
            payloads = [_json_decode(raw.decode()) for _, raw in items]
        except ValueError as exc:
            raise LogCorrupt(f"{path}: a message on {topic} is not valid JSON: {exc}") from exc
        if any(p.__class__ is not dict for p in payloads):
            raise LogCorrupt(f"{path}: a message on {topic} is not a JSON object")
        times = np.fromiter((ns for ns, _ in items), dtype=np.int64, count=len(items)) / 1e9
        decoded[topic] = (times, payloads)

    def get(name: str) -> tuple[np.ndarray, list[dict[str, Any]]]:
        return decoded.pop(name, (np.empty(0), []))

    known_fixed = {
        TELEMETRY_RAW.name: TELEMETRY_FIELDS,
        COMMAND_REQUESTED.name: COMMAND_KEYS,
        COMMAND_APPLIED.name: COMMAND_KEYS,
    }
    counts = {topic: len(items) for topic, items in by_topic.items()}
    fixed = {name: numeric_columns(*get(name), keys) for name, keys in known_fixed.items()}
    filtered_t, filtered_p = get(TELEMETRY_FILTERED.name)
    status_t, status_p = get(VEHICLE_STATUS.name)
    pose_t, pose_p = get(POSE.name)
    events_t, events_p = get(EVENTS.name)
    return EpisodeLog(
        path=path,
        metadata=_codec.decode_metadata(meta[METADATA_EPISODE]),
        results=_codec.decode_metadata(meta.get(METADATA_RESULTS, {})),
        recovered=recovery is not None,
        recovery=recovery,
        telemetry_raw=fixed[TELEMETRY_RAW.name],
        telemetry_filtered=free_columns(filtered_t, filtered_p, STATE_KEYS) if filtered_p else empty_like(STATE_KEYS),
        commands_requested=fixed[COMMAND_REQUESTED.name],
        commands_applied=fixed[COMMAND_APPLIED.name],
        events=tuple(_event(t, p) for t, p in zip(events_t, events_p)),
        controller_internals=free_columns(*get(CONTROLLER_INTERNALS.name)),
        loop_timing=free_columns(*get(LOOP_TIMING.name)),
        link_health=free_columns(*get(LINK_HEALTH.name)),
        vehicle_status=_status_columns(status_t, status_p),
        pose=_pose_columns(pose_t, pose_p),
        message_counts=counts,
        other_topics={topic: [(float(t), _codec.decode_value(p)) for t, p in zip(*tp)] for topic, tp in decoded.items()},
    )


def _event(t_s: float, payload: dict[str, Any]) -> Event:
    try:
        level = LogLevel(int(payload.get("level", 0)))
    except ValueError:
        level = LogLevel.UNKNOWN
    return Event(
        t_s=float(t_s),
        level=level,
        name=str(payload.get("name", "")),
        message=str(payload.get("message", "")),
        values=_codec.decode_value(payload.get("values") or {}),
    )


def _status_columns(times: np.ndarray, payloads: list[dict[str, Any]]) -> Columns:
    faults = np.empty(len(payloads), dtype=object)
    faults[:] = [tuple(p.get("faults", ())) for p in payloads]
    return {
        "t_s": times,
        "time_s": np.array([float(p.get("time_s", np.nan)) for p in payloads], dtype=np.float64),
        "armed": np.array([bool(p.get("armed")) for p in payloads], dtype=bool),
        "deadman": np.array([bool(p.get("deadman")) for p in payloads], dtype=bool),
        "rejected_commands": np.array([int(p.get("rejected_commands", 0)) for p in payloads], dtype=np.int64),
        "faults": faults,
    }


def _pose_columns(times: np.ndarray, payloads: list[dict[str, Any]]) -> Columns:
    def col(part: str, key: str) -> np.ndarray:
        return np.array([float(p["pose"][part][key]) for p in payloads], dtype=np.float64)

    try:
        x, y, z = (col("position", k) for k in "xyz")
        qx, qy, qz, qw = (col("orientation", k) for k in "xyzw")
    except (KeyError, TypeError, ValueError) as exc:
        raise LogCorrupt(f"a /pose message is not a foxglove.PoseInFrame: {exc!r}") from exc
    phi, theta, psi = _codec.quaternion_to_euler(qx, qy, qz, qw)
    return {"t_s": times, "x": x, "y": y, "z": z, "qx": qx, "qy": qy, "qz": qz, "qw": qw,
            "phi": phi, "theta": theta, "psi": psi}
