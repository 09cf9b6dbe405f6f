"""Recovery of an episode log whose writer died: rewrite what survived as a valid, indexed MCAP."""

from __future__ import annotations

import io
import os
import pathlib
import tempfile
from dataclasses import dataclass
from typing import IO

from mcap.writer import CompressionType, Writer

from hil.logs._scan import ScanResult, scan
from hil.logs.errors import LogError, LogTruncated
from hil.logs.writer import DEFAULT_CHUNK_SIZE, LIBRARY


@dataclass(frozen=True, slots=True)
class RecoveryReport:
    """What recovery kept and lost.

    Attributes:
        source: the damaged file.
        output: the rewritten file (None when recovered in memory).
        messages_kept: messages in the output.
        messages_orphaned: messages dropped because their channel record was lost.
        chunks_kept: chunks of the source read in full.
        chunks_lost: damaged chunks found in the file: cut off at the end, or failing their CRC
            or decompression. The open chunk of a killed writer was never written, so it leaves
            no trace to count: after a SIGKILL this is usually 0 and what was lost is whatever
            was logged since the last chunk was written (at most 64 KiB, see ``flush()``).
        bytes_dropped: bytes of the source past the last readable record.
        was_complete: the source already had its DataEnd record (the writer finished); nothing
            was lost, the output is only re-indexed.
        stop_reason: why the scan of the source stopped.
        metadata_names: names of the metadata records kept (``results`` is missing after a kill).
    """

    source: pathlib.Path
    output: pathlib.Path | None
    messages_kept: int
    messages_orphaned: int
    chunks_kept: int
    chunks_lost: int
    bytes_dropped: int
    was_complete: bool
    stop_reason: str
    metadata_names: tuple[str, ...]

    def __str__(self) -> str:
        if self.was_complete:
            state = "the file was complete; re-indexed"
        else:
            state = f"no footer, the writer did not finish; scan stopped at {self.stop_reason}"
        return (
            f"{self.source}: kept {self.messages_kept} messages in {self.chunks_kept} chunks; "
            f"dropped {self.chunks_lost} damaged chunk(s), {self.messages_orphaned} orphaned messages "
            f"and {self.bytes_dropped} trailing bytes ({state})"
        )


def default_output(path_in: str | os.PathLike[str]) -> pathlib.Path:
    """``dive.mcap`` -> ``dive.recovered.mcap`` beside it."""
    p = pathlib.Path(path_in)
    return p.with_name(f"{p.stem}.recovered{p.suffix or '.mcap'}")


def read_bytes(path: pathlib.Path) -> bytes:
    """The file's bytes.

    Raises:
        LogError: the file cannot be read (missing, a directory, no permission).
    """
    try:
        return path.read_bytes()
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from exc


def scan_file(path: pathlib.Path) -> ScanResult:
    """Scan a file and insist that it holds at least its Header record.

    Raises:
        LogCorrupt: not an MCAP file.
        LogTruncated: cut before the Header record; nothing to recover.
    """
    result = scan(read_bytes(path), str(path))
    if result.header is None:
        raise LogTruncated(f"{path}: nothing to recover ({result.stop_reason})")
    return result


def recover(
    path_in: str | os.PathLike[str],
    path_out: str | os.PathLike[str] | None = None,
    *,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
) -> RecoveryReport:
    """Rewrite what survives of ``path_in`` as a valid, indexed MCAP file.

    Everything up to the last complete chunk is kept: schemas, channels, messages, metadata
    (the episode metadata is written first, so a killed dive keeps it; ``results`` is written
    at close, so it does not). The output is written to a temporary file and renamed, so
    ``path_out`` may equal ``path_in``.

    Args:
        path_in: the damaged (or complete) log.
        path_out: where to write; default ``<stem>.recovered.mcap`` beside the input.
        chunk_size: uncompressed chunk size of the output, bytes.

    Raises:
        LogCorrupt: not an MCAP file.
        LogTruncated: cut before the Header record.
        LogError: the output cannot be written.
    """
    source = pathlib.Path(path_in)
    out = pathlib.Path(path_out) if path_out is not None else default_output(source)
    result = scan_file(source)
    tmp_name = ""
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
        with os.fdopen(fd, "wb") as stream:
            kept, orphaned = rewrite(result, stream, chunk_size=chunk_size)
        os.replace(tmp_name, out)
    except OSError as exc:
        _unlink_quietly(tmp_name)
        raise LogError(f"{out}: cannot write the recovered log: {exc.strerror or exc}") from exc
    except BaseException:
        _unlink_quietly(tmp_name)
        raise
    return _report(source, out, result, kept, orphaned)


def recover_to_memory(path_in: pathlib.Path) -> tuple[ScanResult, RecoveryReport]:
    """Scan a damaged file without writing anything (what the reader does on open).

    Raises:
        LogCorrupt: not an MCAP file.
        LogTruncated: cut before the Header record.
    """
    result = scan_file(path_in)
    kept = sum(1 for m in result.messages if m.channel_id in result.channels)
    return result, _report(path_in, None, result, kept, len(result.messages) - kept)


def rewrite(result: ScanResult, stream: IO[bytes] | io.BytesIO, *, chunk_size: int = DEFAULT_CHUNK_SIZE) -> tuple[int, int]:
    """Write a scan as a complete MCAP file to ``stream``; returns (messages kept, orphaned)."""
    writer = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    header = result.header
    writer.start(profile=header.profile if header else "", library=header.library if header else LIBRARY)
    for record in result.metadata:
        writer.add_metadata(record.name, record.metadata)
    for record in result.attachments:
        writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
    # The writer numbers schemas and channels itself; map the old ids onto the new ones.
    schema_ids = {0: 0}
    for sid in sorted(result.schemas):
        s = result.schemas[sid]
        schema_ids[sid] = writer.register_schema(s.name, s.encoding, s.data)
    channel_ids: dict[int, int] = {}
    for cid in sorted(result.channels):
        c = result.channels[cid]
        if c.schema_id in schema_ids:
            channel_ids[cid] = writer.register_channel(c.topic, c.message_encoding, schema_ids[c.schema_id], c.metadata)
    kept = orphaned = 0
    for m in result.messages:
        new_id = channel_ids.get(m.channel_id)
        if new_id is None:
            orphaned += 1
            continue
        writer.add_message(new_id, m.log_time, m.data, m.publish_time, m.sequence)
        kept += 1
    writer.finish()
    return kept, orphaned


def _report(source: pathlib.Path, out: pathlib.Path | None, result: ScanResult, kept: int, orphaned: int) -> RecoveryReport:
    return RecoveryReport(
        source=source,
        output=out,
        messages_kept=kept,
        messages_orphaned=orphaned,
        chunks_kept=result.chunks_kept,
        chunks_lost=result.chunks_lost,
        bytes_dropped=0 if result.complete else result.file_size - result.end_offset,
        was_complete=result.complete,
        stop_reason=result.stop_reason,
        metadata_names=tuple(m.name for m in result.metadata),
    )


def _unlink_quietly(name: str) -> None:
    if not name:
        return
    try:
        os.unlink(name)
    except OSError:
        pass
