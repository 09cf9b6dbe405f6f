"""Topics of an episode log and the JSON Schemas of their messages.

Every channel is JSON (``message_encoding="json"``) with a ``jsonschema`` schema. Where Foxglove
publishes a well-known schema that fits (``foxglove.PoseInFrame`` for the pose,
``foxglove.Log`` for events), the schema is registered under Foxglove's name and with Foxglove's
required fields, so Foxglove's 3D and Log panels open the dive as it is. The optional, newer
Foxglove fields (``message_id``, ``lineage``) are left out: no producer of ours fills them.

JSON has no NaN or infinity, and Foxglove parses messages with a strict JSON parser, so a
non-finite reading is written as one of the strings in :data:`NON_FINITE_STRINGS`; ``null``
means "no reading". The reader turns both back into floats (NaN for ``null``).
"""

from __future__ import annotations

import enum
import json
from dataclasses import dataclass
from typing import Any

from firmware_iface.messages import TELEMETRY_FIELDS

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
LOG_FORMAT_VERSION = "1"
"""Layout version of an episode log; bump on a breaking change of topics or metadata names."""

METADATA_EPISODE = "episode"
"""MCAP metadata record written at open: scenario, controller, seed, versions, link URL."""
METADATA_RESULTS = "results"
"""MCAP metadata record written at close: task results (absent when the writer was killed)."""
METADATA_FORMAT = "mullaya.log"
"""MCAP metadata record naming the log layout version."""

EXPECTED_METADATA: tuple[tuple[str, ...], ...] = (
    ("scenario",), ("controller", "policy"), ("envelope",), ("seed",), ("software_version",), ("link_url",),
)
"""Episode metadata a log should carry (any one name of each group); ``hil review`` lists the
missing ones. The writer does not insist: a bench test may not have a scenario."""

POSE_FRAME_ID = "NED"
"""Frame of ``/pose``: NED earth frame (x north, y east, z down)."""

NON_FINITE_STRINGS: dict[str, float] = {
    "NaN": float("nan"),
    "Infinity": float("inf"),
    "-Infinity": float("-inf"),
}

STATE_KEYS: tuple[str, ...] = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
"""Navigation state of ``/telemetry/filtered``: eta = (x, y, z, phi, theta, psi) in m and rad,
nu = (u, v, w, p, q, r) in m/s and rad/s."""

COMMAND_KEYS: tuple[str, ...] = ("propeller_rpm", "rudder_rad", "elevator_rad", "time_s")


class LogLevel(enum.IntEnum):
    """Event severity, with the numbers of ``foxglove.LogLevel``."""

    UNKNOWN = 0
    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4
    FATAL = 5

    @classmethod
    def coerce(cls, level: "LogLevel | int | str") -> "LogLevel":
        """A level from an enum, its number, or its name in any case (``"warn"`` too).

        Raises:
            ValueError: unknown level.
        """
        if isinstance(level, cls):
            return level
        if isinstance(level, str):
            name = level.strip().upper()
            name = {"WARN": "WARNING", "CRITICAL": "FATAL"}.get(name, name)
            try:
                return cls[name]
            except KeyError:
                raise ValueError(f"unknown log level {level!r}") from None
        return cls(int(level))


# ----- building blocks ---------------------------------------------------------------------------
_FINITE_OR_TOKEN: dict[str, Any] = {
    "anyOf": [{"type": "number"}, {"enum": list(NON_FINITE_STRINGS)}],
}
_READING: dict[str, Any] = {
    "anyOf": [{"type": "number"}, {"type": "null"}, {"enum": list(NON_FINITE_STRINGS)}],
}
_ANY_VALUE: dict[str, Any] = {
    "type": ["number", "string", "boolean", "null", "array", "object"],
}


def _time(description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
        "description": description,
    }


def _values_object(title: str, description: str, documented: dict[str, str]) -> dict[str, Any]:
    """A free-form object of named values, with the usual keys documented but not required."""
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": {key: dict(_ANY_VALUE, description=text) for key, text in documented.items()},
        "additionalProperties": _ANY_VALUE,
    }


# ----- Foxglove well-known schemas (names and required fields as Foxglove publishes them) ---------
FOXGLOVE_POSE_IN_FRAME: dict[str, Any] = {
    "title": "foxglove.PoseInFrame",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of pose"),
        "frame_id": {"type": "string", "description": "Frame of reference for pose position and orientation"},
        "pose": {
            "title": "foxglove.Pose",
            "description": "Pose in 3D space",
            "type": "object",
            "properties": {
                "position": {
                    "title": "foxglove.Vector3",
                    "description": "Point denoting position in 3D space",
                    "type": "object",
                    "properties": {k: {"type": "number", "description": f"{k} coordinate length"} for k in "xyz"},
                    "required": ["x", "y", "z"],
                },
                "orientation": {
                    "title": "foxglove.Quaternion",
                    "description": "Quaternion denoting orientation in 3D space",
                    "type": "object",
                    "properties": {k: {"type": "number", "description": f"{k} value"} for k in "xyzw"},
                    "required": ["x", "y", "z", "w"],
                },
            },
            "required": ["position", "orientation"],
        },
    },
    "required": ["timestamp", "frame_id", "pose"],
}

FOXGLOVE_LOG: dict[str, Any] = {
    "title": "foxglove.Log",
    "description": "A log message",
    "type": "object",
    "properties": {
        "timestamp": _time("Timestamp of log message"),
        "level": {
            "title": "foxglove.LogLevel",
            "description": "Log level",
            "oneOf": [{"title": lv.name, "const": int(lv)} for lv in LogLevel],
        },
        "message": {"type": "string", "description": "Log message"},
        "name": {"type": "string", "description": "Process or node name"},
        "file": {"type": "string", "description": "Filename"},
        "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
        # Not Foxglove's: our structured event payload. Foxglove's schema allows extra properties
        # and its Log panel ignores them, so one message carries both the text and the numbers.
        "values": {"type": "object", "additionalProperties": _ANY_VALUE,
                   "description": "MULLAYA: named values of the event (limits, measured values)"},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}

# ----- MULLAYA schemas --------------------------------------------------------------------------
_TELEMETRY_DOC = {
    "time_s": "vehicle time of the snapshot, s",
    "depth_m": "pressure depth, m, positive down",
    "roll_rad": "roll phi, rad", "pitch_rad": "pitch theta, rad", "yaw_rad": "yaw psi, rad",
    "p_rad_s": "roll rate, rad/s", "q_rad_s": "pitch rate, rad/s", "r_rad_s": "yaw rate, rad/s",
    "u_m_s": "surge velocity (DVL), m/s", "v_m_s": "sway velocity, m/s", "w_m_s": "heave velocity, m/s",
    "north_m": "position fix x (NED), m", "east_m": "position fix y (NED), m",
    "propeller_rpm": "propeller feedback, rev/min",
    "rudder_rad": "rudder feedback, rad", "elevator_rad": "elevator feedback, rad",
}

MULLAYA_TELEMETRY: dict[str, Any] = {
    "title": "mullaya.Telemetry",
    "description": "Raw vehicle telemetry as received (firmware_iface.Telemetry); null = no reading",
    "type": "object",
    "properties": {
        name: dict(_FINITE_OR_TOKEN if name == "time_s" else _READING, description=_TELEMETRY_DOC.get(name, ""))
        for name in TELEMETRY_FIELDS
    },
    "required": list(TELEMETRY_FIELDS),
    "additionalProperties": False,
}

_STATE_DOC = {
    "x": "north, m", "y": "east, m", "z": "depth, m (down)",
    "phi": "roll, rad", "theta": "pitch, rad", "psi": "yaw, rad",
    "u": "surge, m/s", "v": "sway, m/s", "w": "heave, m/s",
    "p": "roll rate, rad/s", "q": "pitch rate, rad/s", "r": "yaw rate, rad/s",
}

MULLAYA_NAV_STATE: dict[str, Any] = {
    "title": "mullaya.NavState",
    "description": "Navigation filter output; extra keys (e.g. covariance diagonal) are allowed",
    "type": "object",
    "properties": {key: dict(_FINITE_OR_TOKEN, description=text) for key, text in _STATE_DOC.items()},
    "required": list(STATE_KEYS),
    "additionalProperties": _ANY_VALUE,
}

MULLAYA_ACTUATOR_COMMAND: dict[str, Any] = {
    "title": "mullaya.ActuatorCommand",
    "description": "Actuator set-point (firmware_iface.ActuatorCommand)",
    "type": "object",
    "properties": {
        "propeller_rpm": {"type": "number", "minimum": 0, "description": "rev/min, 0..3000"},
        "rudder_rad": {"type": "number", "description": "rad, + turns the nose to port"},
        "elevator_rad": {"type": "number", "description": "rad, + pitches the nose down"},
        "time_s": {"type": "number", "description": "sender's timestamp, s"},
    },
    "required": list(COMMAND_KEYS),
    "additionalProperties": False,
}

MULLAYA_VEHICLE_STATUS: dict[str, Any] = {
    "title": "mullaya.VehicleStatus",
    "description": "The vehicle's own view of its state (firmware_iface.VehicleStatus)",
    "type": "object",
    "properties": {
        "time_s": {"type": "number"},
        "armed": {"type": "boolean"},
        "deadman": {"type": "boolean"},
        "rejected_commands": {"type": "integer", "minimum": 0},
        "faults": {"type": "array", "items": {"type": "string"}},
    },
    "required": ["time_s", "armed", "deadman", "rejected_commands", "faults"],
    "additionalProperties": False,
}

MULLAYA_CONTROLLER_INTERNALS = _values_object(
    "mullaya.ControllerInternals",
    "Controller or policy internals (references, errors, integrator states, cost), free-form",
    {"cost": "stage cost of this tick"},
)
MULLAYA_LOOP_TIMING = _values_object(
    "mullaya.LoopTiming",
    "Control loop timing, s",
    {"period_s": "time since the previous tick, s", "jitter_s": "period minus nominal, s",
     "compute_s": "time spent in the tick, s", "overruns": "ticks that missed their deadline"},
)
MULLAYA_LINK_HEALTH = _values_object(
    "mullaya.LinkHealth",
    "Link health snapshot (firmware_iface.LinkHealth); nested rates are objects",
    {"connected": "bool", "heartbeat_age_s": "s, null before the first heartbeat",
     "rx_rates_hz": "object kind -> Hz", "rx_count": "messages", "tx_count": "messages",
     "dropped": "frames dropped", "last_error": "text or null"},
)


@dataclass(frozen=True, slots=True)
class Topic:
    """One channel of the episode log.

    Attributes:
        name: MCAP topic.
        schema: JSON Schema of its messages; its ``title`` is the registered schema name.
    """

    name: str
    schema: dict[str, Any]

    @property
    def schema_name(self) -> str:
        """Registered schema name (``foxglove.*`` for Foxglove's well-known schemas)."""
        return str(self.schema["title"])

    def schema_bytes(self) -> bytes:
        """The schema as registered in the file."""
        return json.dumps(self.schema, separators=(",", ":")).encode()


TELEMETRY_RAW = Topic("/telemetry/raw", MULLAYA_TELEMETRY)
TELEMETRY_FILTERED = Topic("/telemetry/filtered", MULLAYA_NAV_STATE)
COMMAND_REQUESTED = Topic("/command/requested", MULLAYA_ACTUATOR_COMMAND)
COMMAND_APPLIED = Topic("/command/applied", MULLAYA_ACTUATOR_COMMAND)
EVENTS = Topic("/events", FOXGLOVE_LOG)
CONTROLLER_INTERNALS = Topic("/controller/internals", MULLAYA_CONTROLLER_INTERNALS)
LOOP_TIMING = Topic("/loop/timing", MULLAYA_LOOP_TIMING)
LINK_HEALTH = Topic("/link/health", MULLAYA_LINK_HEALTH)
VEHICLE_STATUS = Topic("/vehicle/status", MULLAYA_VEHICLE_STATUS)
POSE = Topic("/pose", FOXGLOVE_POSE_IN_FRAME)

TOPICS: tuple[Topic, ...] = (
    TELEMETRY_RAW, TELEMETRY_FILTERED, COMMAND_REQUESTED, COMMAND_APPLIED, EVENTS,
    CONTROLLER_INTERNALS, LOOP_TIMING, LINK_HEALTH, VEHICLE_STATUS, POSE,
)
TOPICS_BY_NAME: dict[str, Topic] = {t.name: t for t in TOPICS}
