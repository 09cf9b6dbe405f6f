"""Schema names, encodings and validation of every logged message against its channel's schema."""

from __future__ import annotations

import json
import math

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader

from hil.logs import TOPICS, LogLevel
from hil.logs._codec import euler_to_quaternion, quaternion_to_euler
from hil.logs.scene_schemas import ALL_TOPICS

from .synth import write_episode


@pytest.fixture(scope="module")
def channels_and_messages(tmp_path_factory):
    path = write_episode(tmp_path_factory.mktemp("sch") / "dive.mcap", 30)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [(s, c, json.loads(m.data)) for s, c, m in reader.iter_messages()]
    return summary, messages


def test_foxglove_topics_use_foxglove_names(channels_and_messages) -> None:
    summary, _ = channels_and_messages
    by_topic = {c.topic: summary.schemas[c.schema_id] for c in summary.channels.values()}
    assert by_topic["/pose"].name == "foxglove.PoseInFrame"
    assert by_topic["/events"].name == "foxglove.Log"
    assert all(s.encoding == "jsonschema" for s in by_topic.values())
    assert all(c.message_encoding == "json" for c in summary.channels.values())
    assert set(by_topic) == {t.name for t in ALL_TOPICS}  # layout 1.0's topics and the scene's (1.1)
    assert all(name.startswith(("foxglove.", "mullaya.")) for name in (s.name for s in by_topic.values()))


def test_every_schema_is_a_valid_json_schema() -> None:
    for topic in TOPICS:
        jsonschema.Draft202012Validator.check_schema(topic.schema)
        assert json.loads(topic.schema_bytes())["title"] == topic.schema_name


def test_every_message_validates_against_its_registered_schema(channels_and_messages) -> None:
    _, messages = channels_and_messages
    validators = {}
    seen = set()
    for schema, channel, payload in messages:
        if schema.id not in validators:
            validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
        validators[schema.id].validate(payload)
        seen.add(channel.topic)
    assert seen == {t.name for t in TOPICS}  # every topic was exercised


def test_the_validation_can_fail() -> None:
    pose = next(t for t in TOPICS if t.name == "/pose")
    validator = jsonschema.Draft202012Validator(pose.schema)
    good = {"timestamp": {"sec": 1, "nsec": 0}, "frame_id": "NED",
            "pose": {"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}}
    validator.validate(good)
    bad = json.loads(json.dumps(good))
    del bad["pose"]["orientation"]["w"]
    assert not validator.is_valid(bad)
    log = jsonschema.Draft202012Validator(next(t for t in TOPICS if t.name == "/events").schema)
    assert not log.is_valid({"timestamp": {"sec": 0, "nsec": 0}, "level": 9, "message": "", "name": "", "file": "", "line": 0})


def test_pose_frame_and_timestamp(channels_and_messages) -> None:
    _, messages = channels_and_messages
    poses = [(p) for _, c, p in messages if c.topic == "/pose"]
    assert {p["frame_id"] for p in poses} == {"NED"}
    assert poses[12]["timestamp"] == {"sec": 1, "nsec": 200_000_000}


def test_quaternion_known_values() -> None:
    x, y, z, w = euler_to_quaternion(0.0, 0.0, math.pi / 2)  # yaw 90 deg: nose east
    assert (x, y) == pytest.approx((0.0, 0.0)) and (z, w) == pytest.approx((math.sqrt(0.5), math.sqrt(0.5)))
    x, y, z, w = euler_to_quaternion(0.0, math.pi / 2 * 0.5, 0.0)  # pitch 45 deg nose up
    assert y == pytest.approx(math.sin(math.pi / 8)) and w == pytest.approx(math.cos(math.pi / 8))
    assert euler_to_quaternion(0.3, 0.0, 0.0)[0] == pytest.approx(math.sin(0.15))


def test_quaternion_matches_the_zyx_rotation_matrix() -> None:
    rng = np.random.default_rng(0)
    for phi, theta, psi in rng.uniform([-3, -1.5, -3], [3, 1.5, 3], size=(50, 3)):
        x, y, z, w = euler_to_quaternion(phi, theta, psi)
        # Rotation matrix of the quaternion vs Rz(psi) Ry(theta) Rx(phi) (Fossen eq. 2.18).
        rq = np.array([
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ])
        c, s = np.cos, np.sin
        rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]])
        ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
        rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
        np.testing.assert_allclose(rq, rz @ ry @ rx, atol=1e-12)
        np.testing.assert_allclose(quaternion_to_euler(x, y, z, w), (phi, theta, psi), atol=1e-9)


@pytest.mark.parametrize(("given", "expected"), [
    ("warning", LogLevel.WARNING), ("WARN", LogLevel.WARNING), (4, LogLevel.ERROR),
    (LogLevel.FATAL, LogLevel.FATAL), ("info", LogLevel.INFO),
])
def test_log_level_coercion(given, expected) -> None:
    assert LogLevel.coerce(given) is expected


def test_log_levels_are_foxglove_numbers() -> None:
    assert [int(level) for level in LogLevel] == [0, 1, 2, 3, 4, 5]
    with pytest.raises(ValueError):
        LogLevel.coerce("chatty")
