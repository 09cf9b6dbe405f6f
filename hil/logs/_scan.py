"""A defensive linear scan of an MCAP file's data section, for recovery and for killed files.

mcap's own readers assume a well-formed file: a seeking reader needs the footer, and the stream
reader raises from deep inside (``struct.error``, ``EndOfFile``, zstd errors) at the first cut
record. This scanner checks every record's length against the file before parsing it, keeps
everything up to the last complete record, skips a complete chunk whose CRC or compression is
bad, and says why it stopped.
"""

from __future__ import annotations

import io
import struct
import zlib
from dataclasses import dataclass, field
from typing import NamedTuple

import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema

from hil.logs.errors import LogCorrupt

MAGIC = bytes((137, 77, 67, 65, 80, 48, 13, 10))
_RECORD_HEAD = struct.Struct("<BQ")
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
_KNOWN_OPCODES = frozenset(int(op) for op in Opcode)


class ScannedMessage(NamedTuple):
    """A message as found in a chunk (a tuple: mcap's ``Message`` dataclass costs more to build)."""

    channel_id: int
    log_time: int
    publish_time: int
    sequence: int
    data: bytes


@dataclass
class ScanResult:
    """What a scan found, in file order.

    Attributes:
        header: the Header record (None if the file is cut before it).
        schemas, channels: by id, from the data section and the chunks.
        messages: every message of a readable chunk, in file order.
        metadata, attachments: records of the data section.
        chunks_kept: chunks read in full.
        chunks_lost: chunks that were cut off at the end or failed their CRC/decompression.
        end_offset: byte offset where the readable data section ends.
        file_size: size of the scanned file, bytes.
        complete: True if the scan reached the DataEnd record (a writer that finished).
        stop_reason: why the scan ended, for reports.
    """

    header: Header | None = None
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[ScannedMessage] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    chunks_kept: int = 0
    chunks_lost: int = 0
    end_offset: int = 0
    file_size: int = 0
    complete: bool = False
    stop_reason: str = ""


def check_magic(data: bytes, where: str) -> None:
    """Raise ``LogCorrupt`` unless ``data`` starts with the MCAP magic."""
    if len(data) < len(MAGIC) or data[: len(MAGIC)] != MAGIC:
        raise LogCorrupt(f"{where}: not an MCAP file (no MCAP magic at the start)")


def scan(data: bytes, where: str = "<bytes>") -> ScanResult:
    """Scan the data section of an MCAP file held in memory.

    Raises:
        LogCorrupt: the data does not start with the MCAP magic.
    """
    check_magic(data, where)
    result = ScanResult(file_size=len(data))
    offset = len(MAGIC)
    size = len(data)
    while True:
        result.end_offset = offset
        if offset + _RECORD_HEAD.size > size:
            result.stop_reason = "end of file" if offset == size else f"file cut inside a record header at byte {offset}"
            return result
        opcode, length = _RECORD_HEAD.unpack_from(data, offset)
        body_start = offset + _RECORD_HEAD.size
        if opcode not in _KNOWN_OPCODES:
            result.stop_reason = f"unknown record opcode 0x{opcode:02x} at byte {offset} (corrupt data)"
            return result
        if body_start + length > size:
            if opcode == Opcode.CHUNK:
                result.chunks_lost += 1
            result.stop_reason = (
                f"file cut inside a {Opcode(opcode).name} record at byte {offset} "
                f"({size - body_start} of {length} bytes present)"
            )
            return result
        body = ReadDataStream(io.BytesIO(data[body_start : body_start + length]))
        try:
            if not _take(result, opcode, body, length):
                result.end_offset = body_start + length
                return result
        except Exception as exc:  # noqa: BLE001 - any parse failure of one record means corruption
            if opcode == Opcode.CHUNK:
                # A complete chunk that does not decode: skip it, the framing still holds.
                result.chunks_lost += 1
            else:
                result.stop_reason = f"corrupt {Opcode(opcode).name} record at byte {offset}: {exc}"
                return result
        offset = body_start + length


def _take(result: ScanResult, opcode: int, body: ReadDataStream, length: int) -> bool:
    """Record one record in ``result``; False when the data section has ended."""
    if opcode == Opcode.HEADER:
        result.header = Header.read(body)
    elif opcode == Opcode.SCHEMA:
        schema = Schema.read(body)
        result.schemas[schema.id] = schema
    elif opcode == Opcode.CHANNEL:
        channel = Channel.read(body)
        result.channels[channel.id] = channel
    elif opcode == Opcode.MESSAGE:
        m = Message.read(body, length)
        result.messages.append(ScannedMessage(m.channel_id, m.log_time, m.publish_time, m.sequence, m.data))
    elif opcode == Opcode.CHUNK:
        # Parse into a list first, so that a chunk failing half-way adds nothing.
        messages: list[ScannedMessage] = []
        _parse_chunk(_chunk_data(Chunk.read(body)), result, messages)
        result.messages.extend(messages)
        result.chunks_kept += 1
    elif opcode == Opcode.METADATA:
        result.metadata.append(Metadata.read(body))
    elif opcode == Opcode.ATTACHMENT:
        result.attachments.append(Attachment.read(body))
    elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
        result.complete = True
        result.stop_reason = "end of data section"
        return False
    # Message indexes and the rest are rebuilt by the writer; nothing to keep.
    return True


def _chunk_data(chunk: Chunk) -> bytes:
    """The uncompressed records of a chunk, CRC checked.

    Raises:
        ValueError: unknown compression, size or CRC mismatch (zstd raises its own error).
    """
    if chunk.compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError(f"chunk holds {len(data)} bytes, its header says {chunk.uncompressed_size}")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


def _parse_chunk(data: bytes, result: ScanResult, messages: list[ScannedMessage]) -> None:
    """Records of an uncompressed chunk. Messages are unpacked with one struct call each:
    mcap's record classes read field by field and cost ten times more, and reading speed
    matters to the learning code."""
    pos, end = 0, len(data)
    head, msg_head = _RECORD_HEAD, _MESSAGE_HEAD
    while pos < end:
        opcode, length = head.unpack_from(data, pos)
        start = pos + head.size
        pos = start + length
        if pos > end:
            raise ValueError("record runs past the end of its chunk")
        if opcode == Opcode.MESSAGE:
            channel_id, sequence, log_time, publish_time = msg_head.unpack_from(data, start)
            messages.append(ScannedMessage(channel_id, log_time, publish_time, sequence, data[start + msg_head.size : pos]))
        elif opcode == Opcode.SCHEMA:
            schema = Schema.read(ReadDataStream(io.BytesIO(data[start:pos])))
            result.schemas[schema.id] = schema
        elif opcode == Opcode.CHANNEL:
            channel = Channel.read(ReadDataStream(io.BytesIO(data[start:pos])))
            result.channels[channel.id] = channel
