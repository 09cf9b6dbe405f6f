"""Episode logs: one MCAP file per episode (JSON + jsonschema, Foxglove well-known schemas where
one fits, 64 KiB zstd chunks), a reader into numpy columns, and recovery of killed dives.

Typical use::

    with EpisodeLogWriter("dive.mcap", {"scenario": "depth_step", "seed": 3}) as log:
        log.telemetry_raw(t, telemetry)
        ...
        log.set_results({"rmse_depth_m": 0.12})
    ep = read_episode("dive.mcap")
    ep.telemetry_filtered["z"]          # numpy array, one value per tick
"""

from hil.logs.errors import LogClosed, LogCorrupt, LogError, LogFormatError, LogTruncated, LogValueError
from hil.logs.reader import EpisodeLog, Event, read_episode
from hil.logs.recover import RecoveryReport, recover
from hil.logs.schemas import STATE_KEYS, TOPICS, LogLevel, Topic
from hil.logs.writer import EpisodeLogWriter

__all__ = [
    "STATE_KEYS",
    "TOPICS",
    "EpisodeLog",
    "EpisodeLogWriter",
    "Event",
    "LogClosed",
    "LogCorrupt",
    "LogError",
    "LogFormatError",
    "LogLevel",
    "LogTruncated",
    "LogValueError",
    "RecoveryReport",
    "Topic",
    "read_episode",
    "recover",
]
