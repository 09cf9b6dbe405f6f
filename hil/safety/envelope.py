"""The safety envelope: checks every tick, independent of (and after) the controller.

The episode manager calls, each control period, :meth:`SafetyEnvelope.check_telemetry` on the raw
snapshot (before it reaches the navigation filter), :meth:`SafetyEnvelope.check_state` on the
filtered state, then passes the controller's command through :meth:`SafetyEnvelope.limit_command`.
Nothing a controller returns reaches the vehicle any other way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from firmware_iface.angles import wrap_angle
from firmware_iface.messages import ActuatorCommand, Telemetry
from hil.navstate import NavState
from hil.safety.config import EnvelopeConfig

ABORT = "abort"
RECOVER = "recover"
RECOVERED = "recovered"
CLAMP = "clamp"


@dataclass(frozen=True)
class Intervention:
    """One envelope event.

    Attributes:
        t_s: episode time, s.
        action: ``abort``, ``recover``, ``recovered`` or ``clamp``.
        limit: which limit, e.g. ``depth.hard``, ``telemetry.stale``, ``geofence``.
        reason: one human-readable line.
        values: the values that triggered it (SI units).
    """

    t_s: float
    action: str
    limit: str
    reason: str
    values: dict[str, float] = field(default_factory=dict)


def inside_polygon(north: float, east: float, polygon: tuple[tuple[float, float], ...]) -> bool:
    """True if (north, east) lies inside the polygon (even-odd rule), m."""
    inside = False
    j = len(polygon) - 1
    for i, (ni, ei) in enumerate(polygon):
        nj, ej = polygon[j]
        if (ei > east) != (ej > east) and north < (nj - ni) * (east - ei) / (ej - ei) + ni:
            inside = not inside
        j = i
    return inside


class SafetyEnvelope:
    """Limits of one episode; keeps the little state it needs (start heading, recovery, last command)."""

    def __init__(self, config: EnvelopeConfig) -> None:
        self.config = config
        self.recovering = False
        self._t0 = 0.0
        self._psi_prev: float | None = None
        self._heading_change = 0.0
        self._last: ActuatorCommand | None = None
        self._last_t: float | None = None
        self._clamping: set[str] = set()

    def start(self, t_s: float, state: NavState) -> None:
        """Begin an episode at time ``t_s`` (s) from ``state`` (the heading change counts from here)."""
        self._t0 = t_s
        self._psi_prev = state.psi
        self._heading_change = 0.0
        self.recovering = False
        # Rate limits start from the disarmed vehicle's neutral actuators.
        self._last = ActuatorCommand.neutral(t_s)
        self._last_t = t_s
        self._clamping.clear()

    def safe_command(self, t_s: float = 0.0) -> ActuatorCommand:
        """Propeller off, rudder centred, elevator nose up: the positively buoyant hull surfaces."""
        return ActuatorCommand(0.0, 0.0, self.config.safe_elevator_rad, t_s)

    # ----- telemetry ---------------------------------------------------------------------------
    def check_telemetry(self, t_s: float, telemetry: Telemetry | None, latency_s: float) -> Intervention | None:
        """Abort on stale, late, non-finite or implausible telemetry; None when it is usable.

        Args:
            t_s: episode time, s.
            telemetry: the newest snapshot (None if none has arrived).
            latency_s: how old the newest snapshot is, s (since receipt, or late by its time stamp).
        """
        c = self.config
        if telemetry is None or latency_s > c.stale_after_s + 1e-9:
            return Intervention(t_s, ABORT, "telemetry.stale",
                                f"no fresh telemetry for {latency_s:.2f} s (limit {c.stale_after_s:g} s)",
                                {"latency_s": latency_s, "limit_s": c.stale_after_s})
        bad = telemetry.non_finite_fields()
        if bad:
            return Intervention(t_s, ABORT, "telemetry.non_finite", f"non-finite telemetry: {', '.join(bad)}",
                                {name: float(getattr(telemetry, name)) for name in bad})
        checks = [
            ("depth_m", telemetry.depth_m, c.min_depth_m, c.max_depth_reading_m),
            ("roll_rad", telemetry.roll_rad, -math.pi - 1e-6, math.pi + 1e-6),
            ("pitch_rad", telemetry.pitch_rad, -math.pi / 2, math.pi / 2),
            ("yaw_rad", telemetry.yaw_rad, -math.pi - 1e-6, math.pi + 1e-6),
        ]
        checks += [(n, getattr(telemetry, n), -c.max_abs_rate_rad_s, c.max_abs_rate_rad_s) for n in ("p_rad_s", "q_rad_s", "r_rad_s")]
        checks += [(n, getattr(telemetry, n), -c.max_abs_speed_m_s, c.max_abs_speed_m_s) for n in ("u_m_s", "v_m_s", "w_m_s")]
        for name, value, lo, hi in checks:
            if value is not None and not lo <= value <= hi:
                return Intervention(t_s, ABORT, "telemetry.out_of_range",
                                    f"{name} = {value:.4g} outside [{lo:.4g}, {hi:.4g}]", {name: value, "min": lo, "max": hi})
        return None

    # ----- state -------------------------------------------------------------------------------
    def check_state(self, t_s: float, state: NavState, telemetry: Telemetry | None = None) -> list[Intervention]:
        """Depth, attitude, heading, geofence and duration limits.

        Depth, pitch and roll are judged on the worse of the filtered state and the raw reading
        (when ``telemetry`` has one), so neither a filter's lag nor a filter bug can hide a breach.
        Heading change, geofence and the depth prediction use the filtered state.
        """
        c = self.config
        out: list[Intervention] = []
        if self._psi_prev is None:
            self._psi_prev = state.psi
        self._heading_change += wrap_angle(state.psi - self._psi_prev)
        self._psi_prev = state.psi
        z_dot = state.velocity_ned()[2]
        z, theta, phi = state.z, state.theta, state.phi
        if telemetry is not None:
            if telemetry.depth_m is not None and telemetry.depth_m > z:
                z = telemetry.depth_m
            if telemetry.pitch_rad is not None and abs(telemetry.pitch_rad) > abs(theta):
                theta = telemetry.pitch_rad
            if telemetry.roll_rad is not None and abs(telemetry.roll_rad) > abs(phi):
                phi = telemetry.roll_rad

        def abort(limit: str, reason: str, **values: float) -> None:
            out.append(Intervention(t_s, ABORT, limit, reason, values))

        if z > c.hard_max_depth_m:
            abort("depth.hard", f"depth {z:.2f} m beyond the hard limit {c.hard_max_depth_m:g} m", depth_m=z, limit_m=c.hard_max_depth_m)
        if abs(theta) > c.max_pitch_rad:
            abort("attitude.pitch", f"pitch {math.degrees(theta):.1f} deg beyond +/-{math.degrees(c.max_pitch_rad):g}",
                  pitch_rad=theta, limit_rad=c.max_pitch_rad)
        if abs(phi) > c.max_roll_rad:
            abort("attitude.roll", f"roll {math.degrees(phi):.1f} deg beyond +/-{math.degrees(c.max_roll_rad):g}",
                  roll_rad=phi, limit_rad=c.max_roll_rad)
        if abs(self._heading_change) > c.max_heading_change_rad:
            abort("heading", f"heading changed {math.degrees(self._heading_change):.0f} deg in this episode "
                  f"(limit {math.degrees(c.max_heading_change_rad):g})",
                  heading_change_rad=self._heading_change, limit_rad=c.max_heading_change_rad)
        if not inside_polygon(state.x, state.y, c.geofence_polygon_ne):
            abort("geofence", f"position ({state.x:.1f}, {state.y:.1f}) m outside the geofence", north_m=state.x, east_m=state.y)
        if t_s - self._t0 > c.max_duration_s:
            abort("duration", f"episode ran {t_s - self._t0:.1f} s (limit {c.max_duration_s:g} s)",
                  elapsed_s=t_s - self._t0, limit_s=c.max_duration_s)

        predicted = z + max(0.0, z_dot) * c.lookahead_s
        if not self.recovering and (z > c.soft_max_depth_m or predicted > c.soft_max_depth_m):
            self.recovering = True
            out.append(Intervention(t_s, RECOVER, "depth.soft",
                                    f"depth {z:.2f} m (predicted {predicted:.2f} m) past the soft limit {c.soft_max_depth_m:g} m: recovering",
                                    {"depth_m": z, "predicted_m": predicted, "z_dot_m_s": z_dot, "limit_m": c.soft_max_depth_m}))
        elif self.recovering and z < c.soft_max_depth_m - c.recovery_hysteresis_m and z_dot <= 0.0:
            self.recovering = False
            out.append(Intervention(t_s, RECOVERED, "depth.soft", f"back at {z:.2f} m: control returned", {"depth_m": z}))
        return out

    # ----- commands ----------------------------------------------------------------------------
    def limit_command(self, t_s: float, requested: ActuatorCommand) -> tuple[ActuatorCommand, list[Intervention]]:
        """The command the vehicle may have: recovery override, clamps, then rate limits."""
        c = self.config
        events: list[Intervention] = []
        if self.recovering:
            rpm, rudder, elevator = c.recovery_rpm, 0.0, -c.max_fin_rad
        else:
            rpm, rudder, elevator = requested.propeller_rpm, requested.rudder_rad, requested.elevator_rad
        clamped = (min(max(rpm, 0.0), c.max_rpm), min(max(rudder, -c.max_fin_rad), c.max_fin_rad),
                   min(max(elevator, -c.max_fin_rad), c.max_fin_rad))
        self._note("command.clamp", clamped != (rpm, rudder, elevator) and not self.recovering, t_s, events,
                   "command clamped to the envelope's actuator limits", {"rpm": rpm, "rudder_rad": rudder, "elevator_rad": elevator})
        rpm, rudder, elevator = clamped
        if self._last is not None and self._last_t is not None:
            dt = max(t_s - self._last_t, 0.0)
            limited = (
                _slew(self._last.propeller_rpm, rpm, c.max_rpm_rate * dt),
                _slew(self._last.rudder_rad, rudder, c.max_fin_rate_rad_s * dt),
                _slew(self._last.elevator_rad, elevator, c.max_fin_rate_rad_s * dt),
            )
            self._note("command.rate", limited != (rpm, rudder, elevator), t_s, events,
                       "command rate-limited", {"rpm": rpm, "rudder_rad": rudder, "elevator_rad": elevator})
            rpm, rudder, elevator = limited
        command = ActuatorCommand(rpm, rudder, elevator, t_s)
        self._last, self._last_t = command, t_s
        return command, events

    def _note(self, limit: str, active: bool, t_s: float, events: list[Intervention], reason: str,
              values: dict[str, float]) -> None:
        # Clamping can last many ticks: log when it starts, not every tick.
        if active and limit not in self._clamping:
            self._clamping.add(limit)
            events.append(Intervention(t_s, CLAMP, limit, reason, values))
        elif not active:
            self._clamping.discard(limit)


def _slew(previous: float, target: float, max_step: float) -> float:
    return previous + min(max(target - previous, -max_step), max_step)
