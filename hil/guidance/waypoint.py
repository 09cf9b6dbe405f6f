"""Waypoint guidance of the paper's waypoint-tracking and depth-control scenarios.

The desired azimuth is psi_d = atan2(y_d - y, x_d - x). The paper writes the elevation as
atan(horizontal / (z_d - z)), which is the angle from the vertical and has the wrong sign for
z down. We use the elevation of the line of sight in the pitch convention (theta > 0 nose-up):

    theta_d = atan2(-(z_d - z), sqrt((x_d - x)^2 + (y_d - y)^2))

so a deeper target (z_d > z) gives a negative (nose-down) theta_d, and theta_d = 0 for a
target at the vehicle's depth. Targets switch at ``switch_radius_m`` (3 m) and the run is
done within ``stop_radius_m`` (1 m) of the last one (3D distances, as in the paper).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from firmware_iface.angles import wrap_angle
from hil.guidance.angles import direction_angles
from hil.guidance.errors import GuidanceError
from hil.navstate import NavState

Point = tuple[float, float, float]


def waypoint_angles(position: Sequence[float], target: Sequence[float]) -> tuple[float, float, float]:
    """Desired azimuth psi_d and elevation theta_d (rad) and 3D distance (m) to ``target``.

    Args:
        position: vehicle [x, y, z], NED, m.
        target: target [x_d, y_d, z_d], NED, m.
    """
    dx, dy, dz = (target[0] - position[0], target[1] - position[1], target[2] - position[2])
    psi_d, theta_d = direction_angles(dx, dy, dz)
    return psi_d, theta_d, math.sqrt(dx * dx + dy * dy + dz * dz)


@dataclass(frozen=True, slots=True)
class WaypointReference:
    """What waypoint guidance asks of the autopilot at one instant.

    Attributes:
        index: index of the active target in the sequence.
        target: active target [x, y, z], m.
        distance_m: 3D distance to the active target, m.
        psi_d, theta_d: desired heading and pitch, rad.
        z_d: desired depth, m (the hold depth if one is set, else the target's depth).
        u_d: desired surge, m/s.
        e_psi: wrap(psi_d - psi) in (-pi, pi], rad; e_theta: theta_d - theta, rad.
        e_u: u_d - u, m/s; e_z: z_d - z, m (positive: go deeper).
        switched: the target changed during this update.
        done: within the stop radius of the last target (latched until ``reset``).
    """

    index: int
    target: Point
    distance_m: float
    psi_d: float
    theta_d: float
    z_d: float
    u_d: float
    e_psi: float
    e_theta: float
    e_u: float
    e_z: float
    switched: bool
    done: bool

    def errors(self) -> dict[str, float]:
        """The policy-state errors by name (``e_psi``, ``e_theta``, ``e_u``, ``e_z``)."""
        return {"e_psi": self.e_psi, "e_theta": self.e_theta, "e_u": self.e_u, "e_z": self.e_z}


class WaypointGuidance:
    """Line-of-sight to a sequence of targets, switching within a radius (stateful: the active index).

    Args:
        targets: target points [x, y, z], NED, m (at least one).
        desired_surge_m_s: u_d, m/s.
        switch_radius_m: go to the next target within this 3D distance, m.
        stop_radius_m: done within this 3D distance of the last target, m.
        hold_depth_m: if given, z_d is this depth instead of the target's (depth control).

    Raises:
        GuidanceError: no targets, non-positive radii, or a stop radius above the switch radius.
    """

    def __init__(
        self,
        targets: Sequence[Sequence[float]],
        desired_surge_m_s: float,
        switch_radius_m: float = 3.0,
        stop_radius_m: float = 1.0,
        hold_depth_m: float | None = None,
    ) -> None:
        if len(targets) == 0:
            raise GuidanceError("waypoint guidance needs at least one target")
        if any(len(t) != 3 for t in targets):
            raise GuidanceError("every target must be [x, y, z]")
        if not 0.0 < stop_radius_m <= switch_radius_m:
            raise GuidanceError(
                f"need 0 < stop radius ({stop_radius_m}) <= switch radius ({switch_radius_m})"
            )
        self.targets: tuple[Point, ...] = tuple(
            (float(t[0]), float(t[1]), float(t[2])) for t in targets
        )
        self.desired_surge_m_s = float(desired_surge_m_s)
        self.switch_radius_m = float(switch_radius_m)
        self.stop_radius_m = float(stop_radius_m)
        self.hold_depth_m = hold_depth_m
        self.reset()

    def reset(self) -> None:
        """Back to the first target, not done."""
        self._index = 0
        self._done = False

    @property
    def index(self) -> int:
        """Index of the active target."""
        return self._index

    @property
    def done(self) -> bool:
        """True once the vehicle came within the stop radius of the last target."""
        return self._done

    def update(self, t: float, state: NavState) -> WaypointReference:
        """Advance the target sequence if due and return the reference for ``state`` (``t`` unused:
        the sequence depends on position only)."""
        position = (state.x, state.y, state.z)
        start = self._index
        psi_d, theta_d, dist = waypoint_angles(position, self.targets[self._index])
        # Loop: a vehicle may already sit inside the next target's radius too.
        while self._index < len(self.targets) - 1 and dist < self.switch_radius_m:
            self._index += 1
            psi_d, theta_d, dist = waypoint_angles(position, self.targets[self._index])
        if self._index == len(self.targets) - 1 and dist < self.stop_radius_m:
            self._done = True
        target = self.targets[self._index]
        z_d = target[2] if self.hold_depth_m is None else float(self.hold_depth_m)
        return WaypointReference(
            index=self._index,
            target=target,
            distance_m=dist,
            psi_d=psi_d,
            theta_d=theta_d,
            z_d=z_d,
            u_d=self.desired_surge_m_s,
            e_psi=wrap_angle(psi_d - state.psi),
            e_theta=theta_d - state.theta,
            e_u=self.desired_surge_m_s - state.u,
            e_z=z_d - state.z,
            switched=self._index != start,
            done=self._done,
        )
