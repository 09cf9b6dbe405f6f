"""The Foxglove scene topics of an episode log (layout version 1.1): the course as a
``foxglove.SceneUpdate``, the frames as ``foxglove.FrameTransform``, the geodetic fix as
``foxglove.LocationFix``, plus the course reference and the envelope margins the plots show.

These are additions to :data:`hil.logs.schemas.TOPICS`: a layout-1.0 reader ignores them. As for
the pose and the events, each Foxglove schema is registered under Foxglove's name with Foxglove's
required fields, so the 3D and Map panels recognise the messages; the optional fields that no
producer of ours fills are left out.
"""

from __future__ import annotations

from typing import Any

from hil.logs.schemas import _READING, TOPICS, Topic, _time, _values_object

LOG_LAYOUT_VERSION = "1.1"
"""Topics of a log: 1.0 is :data:`TOPICS`; 1.1 adds :data:`SCENE_TOPICS`. Additions only, so the
log format version (a breaking change) stays 1."""

ROOT_FRAME_ID = "map"
"""Foxglove's 3D panel draws z up: the root frame is ENU, and ``NED`` hangs below it (``/tf_static``)."""
VEHICLE_FRAME_ID = "vehicle"
"""The body frame (x forward, y starboard, z down), placed in ``NED`` by ``/tf``."""


def _obj(title: str, props: dict[str, Any], required: list[str] | None = None) -> dict[str, Any]:
    return {"title": title, "type": "object", "properties": props,
            "required": list(props) if required is None else required}


_NUM = {"type": "number"}
_VEC3 = _obj("foxglove.Vector3", {k: _NUM for k in "xyz"})
_POINT3 = _obj("foxglove.Point3", {k: _NUM for k in "xyz"})
_QUAT = _obj("foxglove.Quaternion", {k: _NUM for k in "xyzw"})
_POSE = _obj("foxglove.Pose", {"position": _VEC3, "orientation": _QUAT})
_COLOR = _obj("foxglove.Color", {k: {"type": "number", "minimum": 0, "maximum": 1} for k in "rgba"})
_DURATION = {"type": "object", "title": "duration",
             "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}}


def _array(items: dict[str, Any]) -> dict[str, Any]:
    return {"type": "array", "items": items}


_PRIMITIVES: dict[str, dict[str, Any]] = {
    "arrows": _obj("foxglove.ArrowPrimitive", {"pose": _POSE, "shaft_length": _NUM, "shaft_diameter": _NUM,
                                               "head_length": _NUM, "head_diameter": _NUM, "color": _COLOR}),
    "cubes": _obj("foxglove.CubePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR}),
    "spheres": _obj("foxglove.SpherePrimitive", {"pose": _POSE, "size": _VEC3, "color": _COLOR}),
    "cylinders": _obj("foxglove.CylinderPrimitive", {"pose": _POSE, "size": _VEC3, "bottom_scale": _NUM,
                                                     "top_scale": _NUM, "color": _COLOR}),
    "lines": _obj("foxglove.LinePrimitive", {
        "type": {"title": "foxglove.LineType", "oneOf": [{"title": t, "const": i} for i, t in
                                                         enumerate(("LINE_STRIP", "LINE_LOOP", "LINE_LIST"))]},
        "pose": _POSE, "thickness": _NUM, "scale_invariant": {"type": "boolean"}, "points": _array(_POINT3),
        "color": _COLOR, "colors": _array(_COLOR), "indices": _array({"type": "integer", "minimum": 0})}),
    "triangles": _obj("foxglove.TriangleListPrimitive", {
        "pose": _POSE, "points": _array(_POINT3), "color": _COLOR, "colors": _array(_COLOR),
        "indices": _array({"type": "integer", "minimum": 0})}),
    "texts": _obj("foxglove.TextPrimitive", {"pose": _POSE, "billboard": {"type": "boolean"}, "font_size": _NUM,
                                             "scale_invariant": {"type": "boolean"}, "color": _COLOR,
                                             "text": {"type": "string"}}),
    "models": _obj("foxglove.ModelPrimitive", {"pose": _POSE, "scale": _VEC3, "color": _COLOR,
                                               "override_color": {"type": "boolean"}, "url": {"type": "string"},
                                               "media_type": {"type": "string"},
                                               "data": {"type": "string", "contentEncoding": "base64"}}),
}

FOXGLOVE_SCENE_UPDATE: dict[str, Any] = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": _array(_obj("foxglove.SceneEntityDeletion", {
            "timestamp": _time("Timestamp of the deletion"),
            "type": {"title": "foxglove.SceneEntityDeletionType", "oneOf": [{"title": "MATCHING_ID", "const": 0},
                                                                             {"title": "ALL", "const": 1}]},
            "id": {"type": "string"}})),
        "entities": _array(_obj("foxglove.SceneEntity", {
            "timestamp": _time("Timestamp of the entity"),
            "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": _DURATION,
            "frame_locked": {"type": "boolean"},
            "metadata": _array(_obj("foxglove.KeyValuePair", {"key": {"type": "string"}, "value": {"type": "string"}})),
            **{name: _array(schema) for name, schema in _PRIMITIVES.items()},
        })),
    },
    "required": ["deletions", "entities"],
}

FOXGLOVE_FRAME_TRANSFORM: dict[str, Any] = _obj("foxglove.FrameTransform", {
    "timestamp": _time("Timestamp of transform"),
    "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
    "translation": _VEC3, "rotation": _QUAT,
})
FOXGLOVE_FRAME_TRANSFORM["description"] = "A transform between two reference frames in 3D space"

FOXGLOVE_LOCATION_FIX: dict[str, Any] = _obj("foxglove.LocationFix", {
    "timestamp": _time("Timestamp of the message"),
    "frame_id": {"type": "string"},
    "latitude": {"type": "number", "description": "deg"},
    "longitude": {"type": "number", "description": "deg"},
    "altitude": {"type": "number", "description": "m above the origin's surface (negative: below)"},
    "position_covariance": {"type": "array", "items": _NUM, "minItems": 9, "maxItems": 9},
    "position_covariance_type": {"title": "foxglove.PositionCovarianceType",
                                 "oneOf": [{"title": t, "const": i} for i, t in
                                           enumerate(("UNKNOWN", "APPROXIMATED", "DIAGONAL_KNOWN", "KNOWN"))]},
})
FOXGLOVE_LOCATION_FIX["description"] = "A navigation satellite fix for any Global Navigation Satellite System"

MULLAYA_COURSE_REFERENCE: dict[str, Any] = {
    "title": "mullaya.CourseReference",
    "description": "Where the course wants the vehicle now (NED, m): the active target, the hold depth, "
                   "or the path's moving point; null: no such value",
    "type": "object",
    "properties": {"x": _READING, "y": _READING, "z": _READING,
                   "target_index": {"type": ["integer", "null"]},
                   "distance_m": _READING},
    "required": ["x", "y", "z", "target_index", "distance_m"],
    "additionalProperties": False,
}

MULLAYA_ENVELOPE_MARGINS = _values_object(
    "mullaya.EnvelopeMargins",
    "How far the vehicle is inside each envelope limit (negative: past it), m or rad",
    {"soft_depth_m": "soft depth limit - z", "hard_depth_m": "hard depth limit - z",
     "pitch_rad": "max pitch - |theta|", "roll_rad": "max roll - |phi|",
     "heading_rad": "max heading change - |psi - psi0| (unwrapped)",
     "geofence_m": "distance to the nearest fence edge, negative outside"},
)

SCENE = Topic("/scene", FOXGLOVE_SCENE_UPDATE)
TF = Topic("/tf", FOXGLOVE_FRAME_TRANSFORM)
TF_STATIC = Topic("/tf_static", FOXGLOVE_FRAME_TRANSFORM)
LOCATION = Topic("/location", FOXGLOVE_LOCATION_FIX)
COURSE_REFERENCE = Topic("/course/reference", MULLAYA_COURSE_REFERENCE)
ENVELOPE_MARGINS = Topic("/envelope/margins", MULLAYA_ENVELOPE_MARGINS)

SCENE_TOPICS: tuple[Topic, ...] = (SCENE, TF, TF_STATIC, LOCATION, COURSE_REFERENCE, ENVELOPE_MARGINS)
ALL_TOPICS: tuple[Topic, ...] = (*TOPICS, *SCENE_TOPICS)
LATCHED_TOPICS: frozenset[str] = frozenset({SCENE.name, TF_STATIC.name})
"""Written once per dive: a live viewer that connects later is sent the last one again."""
