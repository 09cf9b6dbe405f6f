"""The episode log writer: one MCAP file per episode, JSON messages, small zstd chunks.

Crash safety: the MCAP writer writes a chunk only when it is full (64 KiB uncompressed by
default), when ``flush()`` is called, or when the open chunk would span more than
``max_chunk_span_s`` of episode time. The file is written through an unbuffered handle, so every
finished chunk is in the kernel as soon as it is written: a process killed with SIGKILL loses the
open chunk only, and :func:`hil.logs.recover` turns the rest into an indexed file. With the
default span that is at most the last half second of logged episode time, wherever the dive is
(the first chunk included), which bounds the loss at a kill to 1 s at control rates of 4 Hz and
up (the span, plus up to a period on either side of it).
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Mapping
from typing import Any

from mcap.writer import CompressionType, Writer

import hil
from firmware_iface.messages import TELEMETRY_FIELDS, ActuatorCommand, Telemetry, VehicleStatus
from hil.logs import _codec
from hil.logs.errors import LogClosed, LogError, LogValueError
from hil.logs.scene_schemas import ALL_TOPICS, LOG_LAYOUT_VERSION
from hil.logs.schemas import (
    COMMAND_APPLIED,
    COMMAND_REQUESTED,
    CONTROLLER_INTERNALS,
    EVENTS,
    LINK_HEALTH,
    LOG_FORMAT_VERSION,
    LOOP_TIMING,
    MESSAGE_ENCODING,
    METADATA_EPISODE,
    METADATA_FORMAT,
    METADATA_RESULTS,
    POSE,
    POSE_FRAME_ID,
    SCHEMA_ENCODING,
    TELEMETRY_FILTERED,
    TELEMETRY_RAW,
    VEHICLE_STATUS,
    LogLevel,
    Topic,
)
from hil.logs.sink import MessageSink

DEFAULT_CHUNK_SIZE = 64 * 1024
"""Uncompressed chunk size, bytes: a bound on a chunk of a busy log (a 10 Hz dive's chunks end on
their time span long before)."""

DEFAULT_MAX_CHUNK_SPAN_S = 0.5
"""A chunk holds at most this much episode time, s: what a SIGKILL can lose of a dive's log.
Its CPU and file-size cost is measured by ``benchmarks/bench_logging.py`` (docs/safety.md)."""

_MESSAGE_OVERHEAD = 31
"""Bytes of a Message record besides its data (opcode, length, channel, sequence, two times)."""

LIBRARY = f"mullaya-hil/{hil.__version__}"


class _UnbufferedFile:
    """A write-only file without a user-space buffer.

    mcap's ``Writer`` wraps a ``RawIOBase`` in a ``BufferedWriter``; this class is not one, so
    each record the writer emits goes straight to ``os.write`` and survives a SIGKILL.
    """

    def __init__(self, path: pathlib.Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            view = view[n:]
            self._pos += n
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        """Nothing to do: there is no buffer (``fsync`` is separate)."""

    def fsync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


class EpisodeLogWriter:
    """Writes one episode to an MCAP file.

    Use as a context manager; ``close()`` writes the results metadata, the summary and the
    index, and is safe to call twice. Times ``t_s`` are episode time in seconds (virtual time
    in SIL), stored as MCAP log time in ns.

    Args:
        path: the ``.mcap`` file to create (overwritten if it exists; missing folders are made).
        metadata: episode metadata (scenario, controller or policy and its hash, envelope
            config, seed, link URL, ...), JSON-able values; ``software_version`` is added when
            absent. Written at once, so a killed dive keeps it.
        chunk_size: uncompressed chunk size, bytes.
        max_chunk_span_s: close a chunk once it spans this much episode time, s (None: never).
        sink: also hands every message to this sink (a live viewer), as written.

    Raises:
        LogValueError: ``chunk_size`` is not positive or ``max_chunk_span_s`` is negative.
        LogError: the file cannot be created or the metadata is not JSON-able.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        metadata: Mapping[str, Any] | None = None,
        *,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        max_chunk_span_s: float | None = DEFAULT_MAX_CHUNK_SPAN_S,
        sink: MessageSink | None = None,
    ) -> None:
        self.path = pathlib.Path(path)
        if chunk_size <= 0:
            raise LogValueError(f"chunk_size must be positive, got {chunk_size!r}")
        try:
            self._max_span_ns = None if max_chunk_span_s is None else _codec.time_ns(max_chunk_span_s)
        except ValueError as exc:
            raise LogValueError(f"max_chunk_span_s: {exc}") from exc
        meta = dict(metadata or {})
        meta.setdefault("software_version", hil.__version__)
        try:
            encoded_meta = _codec.encode_metadata(meta)
        except TypeError as exc:
            raise LogError(f"episode metadata is not JSON-able: {exc}") from exc
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = _UnbufferedFile(self.path)
        except OSError as exc:
            raise LogError(f"{self.path}: cannot create the log: {exc.strerror or exc}") from exc
        self._chunk_size = int(chunk_size)
        self._chunk_first_ns: int | None = None  # earliest and latest stamp in the open chunk
        self._chunk_last_ns: int | None = None
        self._chunk_bytes = 0
        self._channels: dict[str, int] = {}
        self._results: dict[str, Any] = {}
        self._closed = False
        self._sink = sink
        self.message_count = 0
        try:
            # The chunk policy is ours (size and time span), so mcap's own size limit is out of reach.
            self._writer = Writer(self._file, chunk_size=1 << 62, compression=CompressionType.ZSTD)
            self._writer.start(profile="", library=LIBRARY)
            # Metadata records are written at once, outside chunks: a killed dive keeps them.
            self._writer.add_metadata(METADATA_FORMAT, {"format_version": LOG_FORMAT_VERSION,
                                                         "layout_version": LOG_LAYOUT_VERSION, "library": LIBRARY})
            self._writer.add_metadata(METADATA_EPISODE, encoded_meta)
            for topic in ALL_TOPICS:
                self._register(topic)
        except OSError as exc:
            self._file.close()
            raise LogError(f"{self.path}: cannot write the log: {exc.strerror or exc}") from exc

    # ----- lifecycle -------------------------------------------------------------------------
    def __enter__(self) -> "EpisodeLogWriter":
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        """True after ``close()``."""
        return self._closed

    def flush(self, *, fsync: bool = False) -> None:
        """Write the open chunk now, so that a kill loses nothing logged so far.

        Args:
            fsync: also ask the kernel to put the file on disk (survives a power cut; slow).
        """
        self._check_open()
        self._end_chunk()
        if fsync:
            self._file.fsync()

    def set_results(self, results: Mapping[str, Any]) -> None:
        """Task results (tracking errors, cost, outcome) to write as metadata at close; merged
        with earlier calls.

        Raises:
            LogError: a value is not JSON-able (checked now, not at close).
        """
        self._check_open()
        try:
            _codec.encode_metadata(results)
        except TypeError as exc:
            raise LogError(f"results are not JSON-able: {exc}") from exc
        self._results.update(results)

    def close(self) -> None:
        """Write the results, summary and index and close the file; safe to call twice."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._results:
                self._writer.add_metadata(METADATA_RESULTS, _codec.encode_metadata(self._results))
            self._writer.finish()
        except OSError as exc:
            raise LogError(f"{self.path}: cannot finish the log: {exc.strerror or exc}") from exc
        finally:
            self._file.close()

    # ----- topics ------------------------------------------------------------------------------
    def telemetry_raw(self, t_s: float, telemetry: Telemetry) -> None:
        """Raw telemetry as received from the link (``null`` fields: no reading)."""
        self._write(TELEMETRY_RAW, t_s, {name: getattr(telemetry, name) for name in TELEMETRY_FIELDS})

    def telemetry_filtered(self, t_s: float, state: Mapping[str, Any]) -> None:
        """Navigation filter output: x, y, z, phi, theta, psi, u, v, w, p, q, r (m, rad, m/s,
        rad/s) plus optional extras (e.g. ``P_diag`` as a list, or ``var_z`` scalars)."""
        self._write(TELEMETRY_FILTERED, t_s, state)

    def command_requested(self, t_s: float, command: ActuatorCommand) -> None:
        """The command the controller or policy asked for, before the safety envelope."""
        self._write(COMMAND_REQUESTED, t_s, _command(command))

    def command_applied(self, t_s: float, command: ActuatorCommand) -> None:
        """The command sent to the vehicle, after the safety envelope."""
        self._write(COMMAND_APPLIED, t_s, _command(command))

    def event(
        self,
        t_s: float,
        level: LogLevel | int | str,
        name: str,
        message: str,
        values: Mapping[str, Any] | None = None,
    ) -> None:
        """An event (envelope intervention, state change, fault) as a ``foxglove.Log``.

        Args:
            level: a :class:`LogLevel`, its number, or its name (``"warning"``).
            name: short dotted event name, e.g. ``"envelope.depth_limit"``.
            message: one human line.
            values: named values (limits, measured values).

        Raises:
            LogValueError: unknown level.
        """
        try:
            lv = LogLevel.coerce(level)
        except ValueError as exc:
            raise LogValueError(str(exc)) from exc
        ns = self._ns(t_s)
        payload = {
            "timestamp": _codec.foxglove_time(ns),
            "level": int(lv),
            "message": str(message),
            "name": str(name),
            "file": "",
            "line": 0,
            "values": dict(values or {}),
        }
        self._add(EVENTS, ns, payload)

    def controller_internals(self, t_s: float, values: Mapping[str, Any]) -> None:
        """Controller or policy internals: references, errors, integrator states, stage cost."""
        self._write(CONTROLLER_INTERNALS, t_s, values)

    def loop_timing(self, t_s: float, values: Mapping[str, Any]) -> None:
        """Control loop timing (period, jitter, compute time, overruns), s."""
        self._write(LOOP_TIMING, t_s, values)

    def link_health(self, t_s: float, health: Mapping[str, Any] | Any) -> None:
        """Link health, as a dict or a ``firmware_iface.LinkHealth``."""
        self._write(LINK_HEALTH, t_s, health if isinstance(health, Mapping) else _codec.to_jsonable(health, strict=False))

    def vehicle_status(self, t_s: float, status: VehicleStatus) -> None:
        """The vehicle's status (armed, deadman, rejected commands, faults)."""
        self._write(VEHICLE_STATUS, t_s, {
            "time_s": status.time_s,
            "armed": status.armed,
            "deadman": status.deadman,
            "rejected_commands": int(status.rejected_commands),
            "faults": list(status.faults),
        })

    def pose(self, t_s: float, x: float, y: float, z: float, phi: float, theta: float, psi: float) -> None:
        """Vehicle pose in NED (m) from roll, pitch, yaw (rad), as a ``foxglove.PoseInFrame``."""
        ns = self._ns(t_s)
        qx, qy, qz, qw = _codec.euler_to_quaternion(phi, theta, psi)
        self._add(POSE, ns, {
            "timestamp": _codec.foxglove_time(ns),
            "frame_id": POSE_FRAME_ID,
            "pose": {
                "position": {"x": float(x), "y": float(y), "z": float(z)},
                "orientation": {"x": qx, "y": qy, "z": qz, "w": qw},
            },
        })

    def publish(self, topic: Topic, t_s: float, payload: Mapping[str, Any]) -> None:
        """A message on any registered topic (the scene topics of :mod:`hil.logs.scene_schemas`).

        Raises:
            LogValueError: ``topic`` is not one of the log's topics.
        """
        if topic.name not in self._channels:
            raise LogValueError(f"{topic.name} is not a topic of the episode log")
        self._write(topic, t_s, payload)

    # ----- internals ---------------------------------------------------------------------------
    def _register(self, topic: Topic) -> None:
        schema_id = self._writer.register_schema(topic.schema_name, SCHEMA_ENCODING, topic.schema_bytes())
        self._channels[topic.name] = self._writer.register_channel(topic.name, MESSAGE_ENCODING, schema_id)
        if self._sink is not None:
            self._sink.add_topic(topic)
        # Schemas and channels go into the first chunk; count them towards its size.
        self._chunk_bytes += len(topic.schema_bytes()) + len(topic.name) + 64

    def _check_open(self) -> None:
        if self._closed:
            raise LogClosed(f"{self.path}: the episode log is closed")

    def _ns(self, t_s: float) -> int:
        try:
            return _codec.time_ns(t_s)
        except (TypeError, ValueError) as exc:
            raise LogValueError(str(exc)) from exc

    def _write(self, topic: Topic, t_s: float, payload: Mapping[str, Any]) -> None:
        self._add(topic, self._ns(t_s), payload)

    def _add(self, topic: Topic, ns: int, payload: Mapping[str, Any]) -> None:
        self._check_open()
        data = _codec.dumps(payload)
        first, last = self._chunk_first_ns, self._chunk_last_ns
        if first is not None and last is not None and self._max_span_ns is not None and (
                max(last, ns) - min(first, ns) > self._max_span_ns):
            # This message would stretch the open chunk past its span: write the chunk first, so
            # the open chunk (all a kill can take) never holds more than the span.
            self._end_chunk()
            first = last = None
        self._writer.add_message(self._channels[topic.name], ns, data, ns, self.message_count)
        self.message_count += 1
        if self._sink is not None:
            self._sink.publish(topic.name, ns, data)
        self._chunk_bytes += len(data) + _MESSAGE_OVERHEAD
        self._chunk_first_ns = ns if first is None else min(first, ns)
        self._chunk_last_ns = ns if last is None else max(last, ns)
        if self._chunk_bytes >= self._chunk_size:
            self._end_chunk()

    def _end_chunk(self) -> None:
        try:
            self._writer.flush()
        except OSError as exc:
            # Disk full or gone: the chunks already written stay recoverable.
            raise LogError(f"{self.path}: cannot write the log: {exc.strerror or exc}") from exc
        finally:
            self._chunk_first_ns = self._chunk_last_ns = None
            self._chunk_bytes = 0


def _command(command: ActuatorCommand) -> dict[str, float]:
    return {
        "propeller_rpm": command.propeller_rpm,
        "rudder_rad": command.rudder_rad,
        "elevator_rad": command.elevator_rad,
        "time_s": command.time_s,
    }
