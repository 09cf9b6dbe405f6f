"""Killed dives, truncated and corrupt files: recovery and clear errors."""

from __future__ import annotations

import os
import pathlib
import signal
import struct
import subprocess
import sys
import threading

import numpy as np
import pytest
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap.writer import Writer

from hil.logs import LogCorrupt, LogError, LogFormatError, LogTruncated, read_episode, recover

from .synth import write_episode

HERE = pathlib.Path(__file__).parent


def _seeking_read(path: pathlib.Path):
    """(summary, messages) with mcap's own seeking reader: proof the file is valid and indexed."""
    with open(path, "rb") as f:
        reader = SeekingReader(f, validate_crcs=True)
        summary = reader.get_summary()
        messages = [(c.topic, m) for _, c, m in reader.iter_messages()]
    return summary, messages


def _chunk_message_counts(path: pathlib.Path) -> list[tuple[int, int]]:
    """(end offset, messages) of every chunk of a complete file."""
    with open(path, "rb") as f:
        reader = SeekingReader(f)
        out = []
        for ci in reader.get_summary().chunk_indexes:
            f.seek(ci.chunk_start_offset + 9)
            chunk = Chunk.read(ReadDataStream(f))
            n = sum(isinstance(r, Message) for r in breakup_chunk(chunk))
            out.append((ci.chunk_start_offset + ci.chunk_length, n))
    return out


# ----- a real process killed with SIGKILL ----------------------------------------------------------
def test_sigkill_mid_dive_then_recover(tmp_path: pathlib.Path) -> None:
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen(
        [sys.executable, str(HERE / "kill_target.py"), str(path), "50"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    watchdog = threading.Timer(30.0, proc.kill)  # bounds the blocking readline below
    watchdog.start()
    flushed = 0
    try:
        while flushed < 400:
            line = proc.stdout.readline()
            if not line:
                break
            flushed = int(line.split()[1])
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        watchdog.cancel()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL, proc.stderr.read()
    assert flushed >= 400

    # Opening the killed file recovers it in memory, without touching it.
    size_before = path.stat().st_size
    ep = read_episode(path)
    assert ep.recovered and ep.recovery is not None and not ep.recovery.was_complete
    assert path.stat().st_size == size_before
    assert ep.metadata["scenario"] == "kill_test" and ep.metadata["seed"] == 7
    assert ep.results == {}  # written only at close
    n = len(ep.telemetry_raw["t_s"])
    assert n >= flushed  # everything flushed before the kill survived
    np.testing.assert_allclose(ep.telemetry_raw["t_s"], np.arange(n) * 0.1)  # and without gaps
    np.testing.assert_array_equal(ep.telemetry_filtered["x"], np.arange(len(ep.telemetry_filtered["x"])))
    assert len(ep.pose["x"]) >= flushed and len(ep.commands_applied["t_s"]) >= flushed
    with pytest.raises(LogTruncated):
        read_episode(path, recover=False)

    # `recover` writes a valid, indexed file that mcap's seeking reader opens.
    report = recover(path)
    out = tmp_path / "killed.recovered.mcap"
    assert report.output == out and out.exists()
    assert report.chunks_lost <= 1 and report.chunks_kept >= flushed // 50
    summary, messages = _seeking_read(out)
    assert summary is not None and summary.chunk_indexes
    assert summary.statistics.message_count == report.messages_kept == len(messages)
    assert sum(t == "/telemetry/raw" for t, _ in messages) == n
    again = read_episode(out)
    assert not again.recovered and len(again.telemetry_raw["t_s"]) == n


# ----- truncation at chosen places --------------------------------------------------------------
@pytest.fixture(scope="module")
def complete_log(tmp_path_factory) -> pathlib.Path:
    return write_episode(tmp_path_factory.mktemp("rec") / "full.mcap", 600)


@pytest.mark.parametrize("fraction", [0.3, 0.55, 0.8])
def test_truncated_file_keeps_every_complete_chunk(complete_log: pathlib.Path, tmp_path, fraction) -> None:
    data = complete_log.read_bytes()
    chunks = _chunk_message_counts(complete_log)
    assert len(chunks) >= 4
    cut = int(len(data) * fraction)
    expected = sum(n for end, n in chunks if end <= cut)
    cut_file = tmp_path / "cut.mcap"
    cut_file.write_bytes(data[:cut])

    report = recover(cut_file, tmp_path / "fixed.mcap")
    assert report.messages_kept == expected > 0
    assert report.bytes_dropped > 0 and not report.was_complete
    _, messages = _seeking_read(tmp_path / "fixed.mcap")
    assert len(messages) == expected
    ep = read_episode(cut_file)
    assert ep.recovered and sum(ep.message_counts.values()) == expected
    assert ep.metadata["scenario"] == "depth_heading_step" and ep.results == {}


def test_cut_inside_a_chunk_counts_the_chunk_lost(complete_log, tmp_path) -> None:
    data = complete_log.read_bytes()
    end_of_second = _chunk_message_counts(complete_log)[1][0]
    with open(complete_log, "rb") as f:
        third = SeekingReader(f).get_summary().chunk_indexes[2]
    cut = third.chunk_start_offset + third.chunk_length // 2
    (tmp_path / "c.mcap").write_bytes(data[:cut])
    report = recover(tmp_path / "c.mcap")
    assert report.chunks_lost == 1 and report.chunks_kept == 2
    assert report.bytes_dropped == cut - end_of_second - _message_index_bytes(data, end_of_second, cut)
    assert "CHUNK" in report.stop_reason


def _message_index_bytes(data: bytes, start: int, stop: int) -> int:
    """Bytes of the message index records between two offsets (kept by the scan, not data)."""
    pos, total = start, 0
    while pos + 9 <= stop:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode != 0x07 or pos + 9 + length > stop:
            break
        total += 9 + length
        pos += 9 + length
    return total


def test_recover_in_place_and_of_a_complete_file(complete_log, tmp_path) -> None:
    copy = tmp_path / "copy.mcap"
    copy.write_bytes(complete_log.read_bytes())
    report = recover(copy, copy)
    assert report.was_complete and report.chunks_lost == 0 and report.bytes_dropped == 0
    ep = read_episode(copy)
    assert not ep.recovered and ep.results["cost"] == 12.5  # results survive a re-index
    assert len(ep.telemetry_raw["t_s"]) == 600
    assert not list(tmp_path.glob(".*.tmp"))  # the temporary file was renamed


# ----- bad input: our errors, never mcap's --------------------------------------------------------
@pytest.mark.parametrize(("content", "error"), [
    (b"", LogCorrupt),
    (b"hello, world\n", LogCorrupt),
    (os.urandom(4096), LogCorrupt),
    (b"\x89MCAP0\r\n", LogTruncated),  # magic only
    (b"\x89MCAP0\r\n" + b"\x01\xff\xff", LogTruncated),  # cut in the header record
    (b"\x89MCAP0\r\n" + os.urandom(4096), LogCorrupt),  # magic then garbage
])
def test_garbage_and_truncated_files_raise_clear_errors(tmp_path, content: bytes, error) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    for call in (lambda: read_episode(bad), lambda: recover(bad)):
        with pytest.raises(error) as info:
            call()
        assert not isinstance(info.value, McapError)
        assert str(bad) in str(info.value)
    assert not (tmp_path / "bad.recovered.mcap").exists()


def test_first_bytes_of_a_real_log_are_truncated_not_a_traceback(complete_log, tmp_path) -> None:
    bad = tmp_path / "short.mcap"
    bad.write_bytes(complete_log.read_bytes()[:20])
    with pytest.raises(LogTruncated, match="nothing to recover"):
        read_episode(bad)


def test_a_damaged_chunk_in_a_complete_file(complete_log, tmp_path) -> None:
    data = bytearray(complete_log.read_bytes())
    with open(complete_log, "rb") as f:
        second = SeekingReader(f).get_summary().chunk_indexes[1]
    middle = second.chunk_start_offset + second.chunk_length // 2
    data[middle : middle + 16] = bytes(16)  # zero 16 bytes of compressed data
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    with pytest.raises(LogCorrupt, match="hil recover"):
        read_episode(bad)
    report = recover(bad)
    counts = _chunk_message_counts(complete_log)
    assert report.chunks_lost == 1 and report.chunks_kept == len(counts) - 1
    _, messages = _seeking_read(report.output)
    assert len(messages) == sum(n for _, n in counts) - counts[1][1]  # all but the damaged chunk's


def test_an_mcap_file_that_is_not_an_episode_log(tmp_path) -> None:
    foreign = tmp_path / "foreign.mcap"
    with open(foreign, "wb") as f:
        w = Writer(f)
        w.start()
        cid = w.register_channel("/x", "json", w.register_schema("x", "jsonschema", b"{}"))
        w.add_message(cid, 1, b"{}", 1)
        w.finish()
    with pytest.raises(LogFormatError, match="not a MULLAYA episode log"):
        read_episode(foreign)


def test_recover_into_a_missing_folder_is_a_log_error(complete_log, tmp_path) -> None:
    with pytest.raises(LogError, match="cannot write the recovered log"):
        recover(complete_log, tmp_path / "no" / "such" / "out.mcap")


def test_missing_file_and_directory(tmp_path) -> None:
    with pytest.raises(LogError, match="cannot read"):
        read_episode(tmp_path / "nope.mcap")
    with pytest.raises(LogError, match="cannot read"):
        read_episode(tmp_path)
