"""The course of a dive as a ``foxglove.SceneUpdate``: targets, path, geofence, depth limits, hull.

Everything is drawn in the ``NED`` frame except the hull, which is locked to the ``vehicle`` frame
that ``/tf`` moves. The course comes from the scenario (:func:`course_of`), the limits from the
envelope in force, so the scene shows what the envelope enforces, not what the file asked for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hil.logs.schemas import POSE_FRAME_ID
from hil.logs.scene_schemas import ROOT_FRAME_ID, VEHICLE_FRAME_ID

if TYPE_CHECKING:
    from hil.guidance.paths import TimedPath
    from hil.safety.config import EnvelopeConfig
    from hil.scenario import Scenario

Point = tuple[float, float, float]

HULL_LENGTH_M = 1.56
"""MULLAYA's length (sim/data/mullaya.toml, the paper's particulars), m."""
HULL_DIAMETER_M = 0.15
"""Its hull diameter, m."""

_PATH_STEP_S = 0.5  # the path is drawn as a strip of points this far apart in time
_SQRT_HALF = math.sqrt(0.5)
NED_IN_ROOT = {"x": _SQRT_HALF, "y": _SQRT_HALF, "z": 0.0, "w": 0.0}
"""Rotation of NED in the ENU root: 180 deg about the north-east diagonal (x<->y, z flips)."""


@dataclass(frozen=True)
class Course:
    """What a dive is asked to do, as the scene and the course reference show it.

    Attributes:
        targets_m: waypoints in order (NED, m); empty for a path.
        switch_radius_m, stop_radius_m: the next target is taken within the first, the course is
            done within the second of the last target, m (None: no targets).
        hold_depth_m: the depth the task holds, m (None: none).
        path: the timed path a path task tracks (None: none).
        duration_s: planned dive length, s.
    """

    targets_m: tuple[Point, ...] = ()
    switch_radius_m: float | None = None
    stop_radius_m: float | None = None
    hold_depth_m: float | None = None
    path: TimedPath | None = None
    duration_s: float = 0.0


def course_of(scenario: Scenario, phase: str = "test", duration_s: float | None = None) -> Course:
    """The course of a ``phase`` dive of ``scenario`` (its targets or path, radii, hold depth)."""
    c = scenario.course
    timed = c.timed_path() if hasattr(c, "timed_path") else None
    return Course(
        targets_m=tuple(tuple(map(float, p)) for p in scenario.targets(phase)),  # type: ignore[misc]
        switch_radius_m=getattr(c, "switch_radius_m", None),
        stop_radius_m=getattr(c, "stop_radius_m", None),
        hold_depth_m=scenario.task.reference_depth_m(scenario),
        path=timed,
        duration_s=float(duration_s if duration_s is not None else scenario.duration_s(phase)),
    )


# ----- primitives --------------------------------------------------------------------------------
def color(r: float, g: float, b: float, a: float = 1.0) -> dict[str, float]:
    """A ``foxglove.Color``."""
    return {"r": r, "g": g, "b": b, "a": a}


def pose(x: float = 0.0, y: float = 0.0, z: float = 0.0,
         orientation: dict[str, float] | None = None) -> dict[str, Any]:
    """A ``foxglove.Pose``."""
    return {"position": {"x": float(x), "y": float(y), "z": float(z)},
            "orientation": orientation or {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def point(p: tuple[float, ...]) -> dict[str, float]:
    """A ``foxglove.Point3``."""
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def entity(entity_id: str, timestamp: dict[str, int], frame_id: str = POSE_FRAME_ID, *,
           frame_locked: bool = False, **primitives: list[dict[str, Any]]) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` that stays until replaced (zero lifetime), with every primitive list."""
    out: dict[str, Any] = {"timestamp": timestamp, "frame_id": frame_id, "id": entity_id,
                           "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": frame_locked, "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        out[kind] = primitives.pop(kind, [])
    if primitives:
        raise TypeError(f"unknown primitive kinds {sorted(primitives)}")
    return out


def line(points: list[tuple[float, ...]], rgba: dict[str, float], *, kind: int = 0,
         thickness: float = 0.3) -> dict[str, Any]:
    """A ``foxglove.LinePrimitive`` (kind 0 strip, 1 loop, 2 list) in metres."""
    return {"type": kind, "pose": pose(), "thickness": thickness, "scale_invariant": False,
            "points": [point(p) for p in points], "color": rgba, "colors": [], "indices": []}


def text(label: str, at: tuple[float, ...], rgba: dict[str, float]) -> dict[str, Any]:
    """A billboard label of fixed screen size."""
    return {"pose": pose(*at), "billboard": True, "font_size": 14.0, "scale_invariant": True,
            "color": rgba, "text": label}


def _sphere(at: tuple[float, ...], diameter: float, rgba: dict[str, float]) -> dict[str, Any]:
    return {"pose": pose(*at), "size": {"x": diameter, "y": diameter, "z": diameter}, "color": rgba}


# ----- the scene ---------------------------------------------------------------------------------
def targets_entity(course: Course, ts: dict[str, int]) -> dict[str, Any]:
    """Each target as two spheres: the switch radius (faint) and the stop radius (solid)."""
    spheres, texts = [], []
    for i, p in enumerate(course.targets_m):
        if course.switch_radius_m:
            spheres.append(_sphere(p, 2 * course.switch_radius_m, color(0.2, 0.6, 1.0, 0.25)))
        if course.stop_radius_m:
            spheres.append(_sphere(p, 2 * course.stop_radius_m, color(0.1, 0.9, 0.3, 0.6)))
        texts.append(text(f"target {i + 1}", (p[0], p[1], p[2] - (course.switch_radius_m or 1.0) - 1.0),
                          color(1, 1, 1)))
    return entity("course/targets", ts, spheres=spheres, texts=texts)


def path_entity(course: Course, ts: dict[str, int]) -> dict[str, Any]:
    """The timed path (the LOS helix) as a line strip over the dive's planned length."""
    lines = []
    if course.path is not None and course.duration_s > 0:
        n = max(2, int(math.ceil(course.duration_s / _PATH_STEP_S)) + 1)
        pts = [tuple(course.path.position(course.duration_s * k / (n - 1))) for k in range(n)]
        lines.append(line(pts, color(1.0, 0.8, 0.1), thickness=0.25))
    return entity("course/path", ts, lines=lines)


def fence_entity(envelope: EnvelopeConfig, ts: dict[str, int]) -> dict[str, Any]:
    """The geofence polygon as a prism from the surface to the hard depth limit."""
    poly = list(envelope.geofence_polygon_ne)
    top = [(n, e, 0.0) for n, e in poly]
    bottom = [(n, e, envelope.hard_max_depth_m) for n, e in poly]
    edges: list[tuple[float, ...]] = []
    for a, b in zip(top, bottom):
        edges += [a, b]
    orange = color(1.0, 0.45, 0.0, 0.9)
    return entity("envelope/geofence", ts, lines=[line(top, orange, kind=1), line(bottom, orange, kind=1),
                                                  line(edges, orange, kind=2)])


def depth_limits_entity(envelope: EnvelopeConfig, ts: dict[str, int]) -> dict[str, Any]:
    """The soft (recovery) and hard (abort) depth limits as thin planes over the fence's extent."""
    norths = [p[0] for p in envelope.geofence_polygon_ne]
    easts = [p[1] for p in envelope.geofence_polygon_ne]
    cn, ce = (min(norths) + max(norths)) / 2, (min(easts) + max(easts)) / 2
    size = {"x": max(norths) - min(norths), "y": max(easts) - min(easts), "z": 0.02}
    cubes = [{"pose": pose(cn, ce, envelope.soft_max_depth_m), "size": size, "color": color(1.0, 0.85, 0.0, 0.12)},
             {"pose": pose(cn, ce, envelope.hard_max_depth_m), "size": size, "color": color(1.0, 0.1, 0.1, 0.18)}]
    texts = [text(f"soft limit {envelope.soft_max_depth_m:g} m", (min(norths), min(easts), envelope.soft_max_depth_m),
                  color(1.0, 0.85, 0.0)),
             text(f"hard limit {envelope.hard_max_depth_m:g} m", (min(norths), min(easts), envelope.hard_max_depth_m),
                  color(1.0, 0.2, 0.2))]
    return entity("envelope/depth_limits", ts, cubes=cubes, texts=texts)


def vehicle_entity(ts: dict[str, int]) -> dict[str, Any]:
    """The hull to scale, locked to the ``vehicle`` frame: a cylinder along body x, a nose arrow."""
    # A cylinder's axis is its z: turn it 90 deg about y onto the body's x.
    along_x = {"x": 0.0, "y": _SQRT_HALF, "z": 0.0, "w": _SQRT_HALF}
    hull = {"pose": pose(orientation=along_x), "size": {"x": HULL_DIAMETER_M, "y": HULL_DIAMETER_M, "z": HULL_LENGTH_M},
            "bottom_scale": 1.0, "top_scale": 1.0, "color": color(0.95, 0.75, 0.1)}
    nose = {"pose": pose(HULL_LENGTH_M / 2), "shaft_length": 0.4, "shaft_diameter": 0.04, "head_length": 0.15,
            "head_diameter": 0.1, "color": color(1.0, 0.2, 0.2)}
    return entity("vehicle/hull", ts, VEHICLE_FRAME_ID, frame_locked=True, cylinders=[hull], arrows=[nose])


def scene_update(course: Course | None, envelope: EnvelopeConfig, ts: dict[str, int]) -> dict[str, Any]:
    """The whole scene of a dive as one ``foxglove.SceneUpdate`` (``course`` None: no scenario)."""
    entities = [fence_entity(envelope, ts), depth_limits_entity(envelope, ts), vehicle_entity(ts)]
    if course is not None:
        entities = [targets_entity(course, ts), path_entity(course, ts), *entities]
    return {"deletions": [], "entities": entities}


def static_transform(ts: dict[str, int]) -> dict[str, Any]:
    """``NED`` in the ENU root frame, so the 3D panel shows depth downwards."""
    return {"timestamp": ts, "parent_frame_id": ROOT_FRAME_ID, "child_frame_id": POSE_FRAME_ID,
            "translation": {"x": 0.0, "y": 0.0, "z": 0.0}, "rotation": dict(NED_IN_ROOT)}
