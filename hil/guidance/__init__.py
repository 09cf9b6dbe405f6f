"""Plant-independent guidance: waypoint line-of-sight, 3D LOS path guidance, parametrised paths."""

from hil.guidance.angles import course_angles, direction_angles, flow_angles, rot_y, rot_z
from hil.guidance.base import Guidance, Reference
from hil.guidance.errors import GuidanceError
from hil.guidance.los import (
    LosGains,
    LosPathFollowing,
    LosPathTracking,
    LosReference,
    desired_course,
    path_angles,
    path_errors,
    steering_angles,
    tracking_speed,
    virtual_point_speed,
)
from hil.guidance.paths import Helix, LinearRamp, Path, StraightLine, TimedPath, paper_helix
from hil.guidance.waypoint import WaypointGuidance, WaypointReference, waypoint_angles

__all__ = [
    "Guidance",
    "GuidanceError",
    "Helix",
    "LinearRamp",
    "LosGains",
    "LosPathFollowing",
    "LosPathTracking",
    "LosReference",
    "Path",
    "Reference",
    "StraightLine",
    "TimedPath",
    "WaypointGuidance",
    "WaypointReference",
    "course_angles",
    "desired_course",
    "direction_angles",
    "flow_angles",
    "paper_helix",
    "path_angles",
    "path_errors",
    "rot_y",
    "rot_z",
    "steering_angles",
    "tracking_speed",
    "virtual_point_speed",
    "waypoint_angles",
]
