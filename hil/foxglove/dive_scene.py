"""What a dive adds to its log for Foxglove: the scene once, then per tick the vehicle's frame, its
geodetic fix, the course reference and the envelope margins.

:class:`DiveScene` hangs off the episode log (``start``) and the manager's tick callback
(``on_tick``); the episode manager knows nothing of it. Each tick costs a few small JSON messages.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from hil.foxglove.address import GeoOrigin
from hil.foxglove.geo import location_fix
from hil.foxglove.scene import Course, scene_update, static_transform
from hil.logs import _codec
from hil.logs.scene_schemas import (
    COURSE_REFERENCE,
    ENVELOPE_MARGINS,
    LOCATION,
    SCENE,
    TF,
    TF_STATIC,
    VEHICLE_FRAME_ID,
)
from hil.logs.schemas import POSE_FRAME_ID

if TYPE_CHECKING:
    from hil.episode.manager import TickInfo
    from hil.logs.writer import EpisodeLogWriter
    from hil.safety.config import EnvelopeConfig


class DiveScene:
    """The Foxglove scene of one dive.

    Args:
        envelope: the envelope in force (limits drawn and margins measured against it).
        course: the scenario's course (None: a dive without scenario shows the envelope only).
        origin: the geodetic point of the NED origin (None: no ``/location``).
    """

    def __init__(self, envelope: EnvelopeConfig, course: Course | None = None, origin: GeoOrigin | None = None) -> None:
        self.envelope, self.course, self.origin = envelope, course, origin
        self._log: EpisodeLogWriter | None = None
        self._target = 0
        self._psi0: float | None = None
        self._psi_prev = 0.0
        self._turn = 0.0

    def start(self, log: EpisodeLogWriter) -> None:
        """Write the scene and the static frame at episode time 0; later ticks go to ``log`` too."""
        self._log, self._target, self._psi0, self._turn = log, 0, None, 0.0
        ts = _codec.foxglove_time(0)
        log.publish(TF_STATIC, 0.0, static_transform(ts))
        log.publish(SCENE, 0.0, scene_update(self.course, self.envelope, ts))

    def on_tick(self, tick: TickInfo) -> None:
        """The vehicle frame, fix, reference and margins at this tick (nothing before ``start``)."""
        log = self._log
        if log is None or log.closed:
            return
        s, t = tick.state, tick.t_s
        ts = _codec.foxglove_time(_codec.time_ns(t))
        qx, qy, qz, qw = _codec.euler_to_quaternion(s.phi, s.theta, s.psi)
        log.publish(TF, t, {"timestamp": ts, "parent_frame_id": POSE_FRAME_ID, "child_frame_id": VEHICLE_FRAME_ID,
                            "translation": {"x": float(s.x), "y": float(s.y), "z": float(s.z)},
                            "rotation": {"x": qx, "y": qy, "z": qz, "w": qw}})
        if self.origin is not None:
            log.publish(LOCATION, t, location_fix(self.origin, ts, VEHICLE_FRAME_ID, s.x, s.y, s.z))
        if self.course is not None:
            log.publish(COURSE_REFERENCE, t, self.reference(t, (s.x, s.y, s.z)))
        log.publish(ENVELOPE_MARGINS, t, self.margins(s.x, s.y, s.z, s.phi, s.theta, s.psi))

    def reference(self, t: float, pos: tuple[float, float, float]) -> dict[str, Any]:
        """Where the course wants the vehicle: the active target (switched within the switch
        radius, as the waypoint guidance does), else the path's point at ``t``; a hold depth
        replaces the reference's z."""
        c = self.course
        assert c is not None
        ref: tuple[float, ...] | None = None
        index: int | None = None
        if c.targets_m:
            while (self._target < len(c.targets_m) - 1 and c.switch_radius_m is not None
                   and math.dist(pos, c.targets_m[self._target]) < c.switch_radius_m):
                self._target += 1
            index, ref = self._target, c.targets_m[self._target]
        elif c.path is not None:
            ref = tuple(float(v) for v in c.path.position(t))
        x, y, z = (None, None, None) if ref is None else ref
        if c.hold_depth_m is not None:
            z = c.hold_depth_m
        dist = math.dist(pos, ref) if ref is not None else None
        return {"x": x, "y": y, "z": z, "target_index": index, "distance_m": dist}

    def margins(self, x: float, y: float, z: float, phi: float, theta: float, psi: float) -> dict[str, float]:
        """How far inside each envelope limit the vehicle is (negative: past it)."""
        env = self.envelope
        if self._psi0 is None:
            self._psi0 = self._psi_prev = psi
        self._turn += math.remainder(psi - self._psi_prev, 2 * math.pi)
        self._psi_prev = psi
        return {
            "soft_depth_m": env.soft_max_depth_m - z,
            "hard_depth_m": env.hard_max_depth_m - z,
            "pitch_rad": env.max_pitch_rad - abs(theta),
            "roll_rad": env.max_roll_rad - abs(phi),
            "heading_rad": env.max_heading_change_rad - abs(self._turn),
            "geofence_m": fence_margin(env.geofence_polygon_ne, x, y),
        }


def fence_margin(polygon: tuple[tuple[float, float], ...], north: float, east: float) -> float:
    """Distance from (north, east) to the polygon's nearest edge, m: positive inside, negative outside."""
    best = math.inf
    inside = False
    n = len(polygon)
    for i in range(n):
        (ax, ay), (bx, by) = polygon[i], polygon[(i + 1) % n]
        dx, dy = bx - ax, by - ay
        length2 = dx * dx + dy * dy
        u = 0.0 if length2 == 0 else max(0.0, min(1.0, ((north - ax) * dx + (east - ay) * dy) / length2))
        best = min(best, math.hypot(north - (ax + u * dx), east - (ay + u * dy)))
        if (ay > east) != (by > east) and north < ax + (east - ay) * dx / dy:
            inside = not inside
    return best if inside else -best
