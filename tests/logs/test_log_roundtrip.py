"""Writer -> reader round trip of every topic, the metadata and the writer's edge cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mcap.reader import make_reader

from .synth import DT_S, METADATA, command_at, state_at, telemetry_at, write_episode
from firmware_iface.messages import TELEMETRY_FIELDS, Telemetry
from hil.logs import (
    STATE_KEYS,
    EpisodeLog,
    EpisodeLogWriter,
    LogClosed,
    LogError,
    LogLevel,
    LogValueError,
    read_episode,
)
from hil.logs._scan import scan

N = 100


@pytest.fixture(scope="module")
def episode(tmp_path_factory: pytest.TempPathFactory) -> EpisodeLog:
    return read_episode(write_episode(tmp_path_factory.mktemp("rt") / "dive.mcap", N))


def test_telemetry_raw_round_trips_none_nan_and_values(episode: EpisodeLog) -> None:
    tel = episode.telemetry_raw
    assert set(tel) == {"t_s", *TELEMETRY_FIELDS}
    np.testing.assert_allclose(tel["t_s"], np.arange(N) * DT_S)
    for i in (0, 3, 7, 10, 99):
        expected = telemetry_at(i).as_dict()
        for name, value in expected.items():
            got = tel[name][i]
            if value is None or math.isnan(value):
                assert math.isnan(got), (i, name)
            else:
                assert got == value, (i, name)  # exact: JSON keeps every float digit
    # The fix is present only every 10th tick.
    assert np.isfinite(tel["north_m"]).sum() == N // 10


def test_non_finite_readings_are_kept_apart_from_missing_ones(tmp_path) -> None:
    path = tmp_path / "nf.mcap"
    with EpisodeLogWriter(path, {}) as log:
        log.telemetry_raw(0.0, Telemetry(time_s=0.0, depth_m=math.inf, roll_rad=-math.inf, pitch_rad=math.nan))
    tel = read_episode(path).telemetry_raw
    assert tel["depth_m"][0] == math.inf and tel["roll_rad"][0] == -math.inf
    assert math.isnan(tel["pitch_rad"][0]) and math.isnan(tel["yaw_rad"][0])
    raw = [m.data for m in scan(path.read_bytes()).messages]
    assert b'"depth_m":"Infinity"' in raw[0] and b'"yaw_rad":null' in raw[0]


def test_filtered_state_and_extras(episode: EpisodeLog) -> None:
    nav = episode.telemetry_filtered
    assert list(nav)[: 1 + len(STATE_KEYS)] == ["t_s", *STATE_KEYS]
    for key in STATE_KEYS:
        np.testing.assert_array_equal(nav[key], [state_at(i)[key] for i in range(N)])
    assert nav["P_diag"].shape == (N, 12) and nav["P_diag"].dtype == np.float64


def test_commands_requested_and_applied_are_kept_apart(episode: EpisodeLog) -> None:
    for cols, applied in ((episode.commands_requested, False), (episode.commands_applied, True)):
        for key in ("propeller_rpm", "rudder_rad", "elevator_rad", "time_s"):
            np.testing.assert_array_equal(cols[key], [getattr(command_at(i, applied), key) for i in range(N)])
    assert episode.commands_requested["elevator_rad"][0] == 0.5
    assert episode.commands_applied["elevator_rad"][0] == 0.3


def test_events(episode: EpisodeLog) -> None:
    assert len(episode.events) == 21
    first, last = episode.events[0], episode.events[-1]
    assert first.level is LogLevel.WARNING and first.name == "envelope.elevator_clip"
    assert first.values == {"requested_rad": 0.5, "applied_rad": 0.3}
    assert first.message == "elevator clipped to 0.3 rad"
    assert last.level is LogLevel.INFO and last.t_s == pytest.approx((N - 1) * DT_S)
    assert [e.t_s for e in episode.events] == sorted(e.t_s for e in episode.events)


def test_free_form_topics(episode: EpisodeLog) -> None:
    ci = episode.controller_internals
    np.testing.assert_allclose(ci["e_z"], [5.0 - state_at(i)["z"] for i in range(N)])
    np.testing.assert_allclose(ci["pid.integral"], 0.01 * np.arange(N))  # nested -> dotted
    assert episode.loop_timing["jitter_s"][2] == pytest.approx(2e-4)
    lh = episode.link_health
    assert lh["connected"].dtype == bool and lh["connected"].all()
    assert lh["rx_rates_hz.telemetry"][0] == 10.0
    assert lh["rx_count"].tolist() == list(range(0, N, 10))
    assert math.isnan(lh["last_error"][0])  # None -> NaN in a numeric column
    vs = episode.vehicle_status
    assert vs["armed"].all() and not vs["deadman"].any()
    assert vs["faults"][5] == ("stuck:rudder",) and vs["faults"][0] == ()


def test_pose_round_trips_through_the_quaternion(episode: EpisodeLog) -> None:
    pose = episode.pose
    for key in ("x", "y", "z", "phi", "theta", "psi"):
        np.testing.assert_allclose(pose[key], [state_at(i)[key] for i in range(N)], atol=1e-12)
    norm = pose["qx"] ** 2 + pose["qy"] ** 2 + pose["qz"] ** 2 + pose["qw"] ** 2
    np.testing.assert_allclose(norm, 1.0, rtol=1e-12)


def test_metadata_and_results_round_trip(episode: EpisodeLog) -> None:
    assert episode.metadata == {**METADATA, "software_version": "0.1.0"}
    assert episode.results == {"rmse_depth_m": 0.42, "cost": 12.5, "success": True}
    assert not episode.recovered and episode.recovery is None
    assert episode.duration_s == pytest.approx((N - 1) * DT_S)
    assert episode.message_counts["/telemetry/raw"] == N


def test_metadata_of_odd_types_is_made_json(tmp_path) -> None:
    path = tmp_path / "m.mcap"
    meta = {"seed": np.int64(5), "gain": np.float32(0.5), "path": tmp_path, "level": LogLevel.INFO,
            "tuple": (1, 2), "nan": math.nan, "software_version": "9.9"}
    with EpisodeLogWriter(path, meta):
        pass
    got = read_episode(path).metadata
    assert got["seed"] == 5 and got["gain"] == 0.5 and got["path"] == str(tmp_path)
    assert got["level"] == 2 and got["tuple"] == [1, 2] and math.isnan(got["nan"])
    assert got["software_version"] == "9.9"  # the caller's value wins over the default
    with pytest.raises(LogError, match="JSON"):
        EpisodeLogWriter(tmp_path / "bad.mcap", {"x": object()})


def test_missing_folders_are_made_and_a_bad_path_is_a_log_error(tmp_path) -> None:
    with EpisodeLogWriter(tmp_path / "runs" / "day1" / "dive.mcap", {}):
        pass
    assert read_episode(tmp_path / "runs" / "day1" / "dive.mcap").metadata["software_version"] == "0.1.0"
    with pytest.raises(LogError, match="cannot create"):
        EpisodeLogWriter(tmp_path / "runs", {})  # a folder


def test_a_full_disk_is_a_log_error_and_the_written_chunks_survive(tmp_path, monkeypatch) -> None:
    import errno

    import hil.logs.writer as writer_module

    path = tmp_path / "full.mcap"
    log = EpisodeLogWriter(path, {"scenario": "disk"})
    for i in range(10):
        log.loop_timing(i * 0.1, {"a": i})
    log.flush()

    def no_space(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(writer_module.os, "write", no_space)
    log.loop_timing(2.0, {"a": 99})
    with pytest.raises(LogError, match="No space left"):
        log.flush()
    with pytest.raises(LogError, match="No space left"):
        log.close()
    monkeypatch.undo()
    ep = read_episode(path)
    assert ep.recovered and ep.loop_timing["a"].tolist() == list(range(10))


def test_results_absent_when_not_set(make_log) -> None:
    assert read_episode(make_log(n_ticks=3, results=False)).results == {}


def test_set_results_merges(tmp_path) -> None:
    path = tmp_path / "r.mcap"
    with EpisodeLogWriter(path, {}) as log:
        log.set_results({"a": 1, "b": 2})
        log.set_results({"b": 3})
    assert read_episode(path).results == {"a": 1, "b": 3}


def test_time_is_episode_seconds_as_log_time_ns(tmp_path) -> None:
    path = tmp_path / "t.mcap"
    with EpisodeLogWriter(path, {}) as log:
        log.loop_timing(1.5, {"a": 1})
        log.loop_timing(0.25, {"a": 0})  # out of order: the reader sorts by time
    with open(path, "rb") as f:
        times = sorted(m.log_time for _, _, m in make_reader(f).iter_messages())
    assert times == [250_000_000, 1_500_000_000]
    cols = read_episode(path).loop_timing
    assert cols["t_s"].tolist() == [0.25, 1.5] and cols["a"].tolist() == [0.0, 1.0]


@pytest.mark.parametrize("bad_t", [-0.1, math.nan, math.inf])
def test_bad_times_and_levels_are_refused(tmp_path, bad_t: float) -> None:
    with EpisodeLogWriter(tmp_path / "b.mcap", {}) as log:
        with pytest.raises(LogValueError):
            log.loop_timing(bad_t, {"a": 1})
        with pytest.raises(LogValueError, match="level"):
            log.event(0.0, "loud", "x", "y")



def test_an_object_without_json_form_is_logged_as_its_repr(tmp_path) -> None:
    class Odd:
        def __repr__(self) -> str:
            return "<Odd>"

    path = tmp_path / "odd.mcap"
    with EpisodeLogWriter(path, {}) as log:  # inside the control loop: never raise for a stray type
        log.controller_internals(0.0, {"x": Odd(), "v": np.float32(0.5), "arr": np.arange(3)})
        log.event(0.0, "info", "e", "m", {"obj": Odd()})
    ep = read_episode(path)
    assert ep.controller_internals["x"][0] == "<Odd>" and ep.controller_internals["v"][0] == 0.5
    assert ep.controller_internals["arr"].tolist() == [[0.0, 1.0, 2.0]]
    assert ep.events[0].values == {"obj": "<Odd>"}


def test_closed_writer_refuses_and_close_is_idempotent(tmp_path) -> None:
    log = EpisodeLogWriter(tmp_path / "c.mcap", {})
    log.close()
    log.close()
    assert log.closed
    with pytest.raises(LogClosed):
        log.pose(0.0, 0, 0, 0, 0, 0, 0)
    with pytest.raises(LogClosed):
        log.flush()


def test_chunks_are_small_zstd(make_log) -> None:
    path = make_log(n_ticks=600)
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    chunks = summary.chunk_indexes
    assert len(chunks) >= 3
    assert {c.compression for c in chunks} == {"zstd"}
    # 64 KiB of records (plus at most one message) per chunk, and well compressed.
    assert max(c.uncompressed_size for c in chunks) < 64 * 1024 + 2048
    assert sum(c.compressed_size for c in chunks) < 0.5 * sum(c.uncompressed_size for c in chunks)


def test_a_slow_log_closes_chunks_by_time_span(tmp_path) -> None:
    path = tmp_path / "slow.mcap"
    with EpisodeLogWriter(path, {}, max_chunk_span_s=5.0) as log:
        for i in range(31):
            log.loop_timing(float(i), {"a": i})  # 1 Hz: 31 s, far below 64 KiB
    with open(path, "rb") as f:
        assert len(make_reader(f).get_summary().chunk_indexes) >= 5


def test_flush_puts_everything_on_disk_while_the_writer_is_open(tmp_path) -> None:
    path = tmp_path / "open.mcap"
    with EpisodeLogWriter(path, {"scenario": "s"}) as log:
        for i in range(5):
            log.loop_timing(i * 0.1, {"a": i})
        assert len(scan(path.read_bytes()).messages) == 0  # still in the open chunk
        log.flush()
        snapshot = path.read_bytes()
    result = scan(snapshot)
    assert len(result.messages) == 5 and not result.complete
    assert [m.name for m in result.metadata] == ["mullaya.log", "episode"]
