"""Envelope configuration: a TOML file, validated before the vehicle is armed."""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any, Mapping
from hil.errors import ConfigError

from firmware_iface.limits import MAX_FIN_ANGLE_RAD, MAX_PROPELLER_RPM

SCHEMA_VERSION = 1


class EnvelopeConfigError(ConfigError):
    """The envelope file is unreadable, malformed or inconsistent; the vehicle must not be armed."""


@dataclass(frozen=True)
class EnvelopeConfig:
    """Every limit of the envelope, SI units (angles in rad; the file uses degrees).

    Attributes:
        soft_max_depth_m, hard_max_depth_m: recovery and abort depths, m.
        recovery_hysteresis_m: recovery ends this far above the soft limit, m.
        lookahead_s: recovery starts when the depth predicted this far ahead passes the soft limit, s.
        recovery_rpm: propeller speed during recovery, rev/min.
        max_pitch_rad, max_roll_rad: attitude limits, rad.
        max_heading_change_rad: limit on |psi - psi_start| (unwrapped), rad.
        geofence_polygon_ne: the fence as (north, east) vertices, m (a box is a 4-gon).
        max_duration_s: longest episode, s.
        stale_after_s: telemetry watchdog, s.
        max_abs_rate_rad_s, max_abs_speed_m_s, min_depth_m, max_depth_reading_m: telemetry range.
        max_rpm, max_fin_rad: command clamps.
        max_rpm_rate, max_fin_rate_rad_s: command rate limits, per second.
        safe_elevator_rad: elevator of the safe state (negative: nose up), rad.
        safe_hold_s: how long the safe state is held before disarming, s.
    """

    soft_max_depth_m: float
    hard_max_depth_m: float
    recovery_hysteresis_m: float
    lookahead_s: float
    recovery_rpm: float
    max_pitch_rad: float
    max_roll_rad: float
    max_heading_change_rad: float
    geofence_polygon_ne: tuple[tuple[float, float], ...]
    max_duration_s: float
    stale_after_s: float
    max_abs_rate_rad_s: float
    max_abs_speed_m_s: float
    min_depth_m: float
    max_depth_reading_m: float
    max_rpm: float
    max_fin_rad: float
    max_rpm_rate: float
    max_fin_rate_rad_s: float
    safe_elevator_rad: float
    safe_hold_s: float

    def __post_init__(self) -> None:
        _check(self)

    def with_limits(self, **changes: Any) -> "EnvelopeConfig":
        """A validated copy with some fields replaced (e.g. a scenario's tighter depth)."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """Plain dict for logs and metadata."""
        return asdict(self)


def _check(c: EnvelopeConfig) -> None:
    for name, value in asdict(c).items():
        if name == "geofence_polygon_ne":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise EnvelopeConfigError(f"{name} must be a finite number, got {value!r}")
    positive = ("hard_max_depth_m", "lookahead_s", "max_pitch_rad", "max_roll_rad", "max_heading_change_rad",
                "max_duration_s", "stale_after_s", "max_abs_rate_rad_s", "max_abs_speed_m_s", "max_rpm",
                "max_fin_rad", "max_rpm_rate", "max_fin_rate_rad_s")
    for name in positive:
        if getattr(c, name) <= 0:
            raise EnvelopeConfigError(f"{name} must be positive, got {getattr(c, name)}")
    if not 0 < c.soft_max_depth_m < c.hard_max_depth_m:
        raise EnvelopeConfigError(
            f"depth limits must satisfy 0 < soft ({c.soft_max_depth_m}) < hard ({c.hard_max_depth_m})"
        )
    if not c.hard_max_depth_m < c.max_depth_reading_m:
        raise EnvelopeConfigError("the hard depth limit must be inside the plausible depth reading range")
    if c.recovery_hysteresis_m < 0 or c.recovery_hysteresis_m >= c.soft_max_depth_m:
        raise EnvelopeConfigError("recovery_hysteresis_m must be in [0, soft_max_m)")
    if not (c.max_pitch_rad < math.pi / 2 and c.max_roll_rad < math.pi):
        raise EnvelopeConfigError("max pitch must be under 90 deg and max roll under 180 deg")
    if not 0 <= c.recovery_rpm <= c.max_rpm:
        raise EnvelopeConfigError("recovery_rpm must be within 0..max_rpm")
    # The clamps, and so the recovery's full nose-up elevator, must be commands the wire can carry,
    # or the envelope flies and then cannot send its own safe state.
    if c.max_rpm > MAX_PROPELLER_RPM:
        raise EnvelopeConfigError(
            f"max_rpm {c.max_rpm:g} exceeds the wire's {MAX_PROPELLER_RPM:g} rpm: the vehicle would refuse it")
    if c.max_fin_rad > MAX_FIN_ANGLE_RAD + 1e-12:
        raise EnvelopeConfigError(
            f"max_fin_deg {math.degrees(c.max_fin_rad):g} exceeds the wire's {math.degrees(MAX_FIN_ANGLE_RAD):g} deg: "
            "the safe and recovery commands could not be sent")
    if abs(c.safe_elevator_rad) > c.max_fin_rad:
        raise EnvelopeConfigError("the safe elevator angle exceeds the fin clamp")
    if c.safe_elevator_rad >= 0:
        # Negative elevator pitches the nose up; the positively buoyant hull then surfaces.
        raise EnvelopeConfigError(
            f"safe elevator_deg must be negative (nose up), got {math.degrees(c.safe_elevator_rad):g} "
            "(positive pitches the nose down and dives)")
    if c.safe_hold_s < 0:
        raise EnvelopeConfigError("safe hold_s must be >= 0")
    poly = c.geofence_polygon_ne
    if len(poly) < 3 or any(len(p) != 2 or not all(math.isfinite(v) for v in p) for p in poly):
        raise EnvelopeConfigError("the geofence needs at least 3 finite (north, east) vertices")
    area = 0.5 * sum(a[0] * b[1] - b[0] * a[1] for a, b in zip(poly, poly[1:] + poly[:1]))
    if abs(area) < 1.0:
        raise EnvelopeConfigError("the geofence encloses (almost) no area")


_LAYOUT: dict[str, dict[str, str]] = {
    "depth": {"soft_max_m": "soft_max_depth_m", "hard_max_m": "hard_max_depth_m",
              "recovery_hysteresis_m": "recovery_hysteresis_m", "lookahead_s": "lookahead_s",
              "recovery_rpm": "recovery_rpm"},
    "attitude": {"max_pitch_deg": "max_pitch_rad", "max_roll_deg": "max_roll_rad"},
    "heading": {"max_change_deg": "max_heading_change_rad"},
    "geofence": {},
    "episode": {"max_duration_s": "max_duration_s"},
    "telemetry": {"stale_after_s": "stale_after_s", "max_abs_rate_rad_s": "max_abs_rate_rad_s",
                  "max_abs_speed_m_s": "max_abs_speed_m_s", "min_depth_m": "min_depth_m",
                  "max_depth_reading_m": "max_depth_reading_m"},
    "command": {"max_rpm": "max_rpm", "max_fin_deg": "max_fin_rad", "max_rpm_rate": "max_rpm_rate",
                "max_fin_rate_deg_s": "max_fin_rate_rad_s"},
    "safe": {"elevator_deg": "safe_elevator_rad", "hold_s": "safe_hold_s"},
}
_BOX_KEYS = ("north_min_m", "north_max_m", "east_min_m", "east_max_m")


def _geofence(table: Mapping[str, Any], origin: str) -> tuple[tuple[float, float], ...]:
    unknown = set(table) - set(_BOX_KEYS) - {"polygon_ne"}
    if unknown:
        raise EnvelopeConfigError(f"{origin}: [geofence] has unknown keys {sorted(unknown)}")
    if "polygon_ne" in table:
        if set(table) & set(_BOX_KEYS):
            raise EnvelopeConfigError(f"{origin}: [geofence] gives both a box and a polygon")
        try:
            return tuple((float(n), float(e)) for n, e in table["polygon_ne"])
        except (TypeError, ValueError) as exc:
            raise EnvelopeConfigError(f"{origin}: polygon_ne must be a list of [north, east] pairs") from exc
    missing = [k for k in _BOX_KEYS if k not in table]
    if missing:
        raise EnvelopeConfigError(f"{origin}: [geofence] is missing {missing}")
    n0, n1, e0, e1 = (table[k] for k in _BOX_KEYS)
    if not (n0 < n1 and e0 < e1):
        raise EnvelopeConfigError(f"{origin}: geofence box must have min < max")
    return ((n0, e0), (n1, e0), (n1, e1), (n0, e1))


def parse_envelope(document: Mapping[str, Any], origin: str = "<mapping>") -> EnvelopeConfig:
    """Build a validated config from a parsed TOML document.

    Raises:
        EnvelopeConfigError: wrong version, unknown or missing keys, bad or inconsistent values.
    """
    if document.get("schema_version") != SCHEMA_VERSION:
        raise EnvelopeConfigError(f"{origin}: schema_version must be {SCHEMA_VERSION}")
    unknown = set(document) - set(_LAYOUT) - {"schema_version"}
    if unknown:
        raise EnvelopeConfigError(f"{origin}: unknown section(s) {sorted(unknown)}")
    values: dict[str, Any] = {}
    for section, keys in _LAYOUT.items():
        table = document.get(section)
        if not isinstance(table, Mapping):
            raise EnvelopeConfigError(f"{origin}: missing section [{section}]")
        if section == "geofence":
            values["geofence_polygon_ne"] = _geofence(table, origin)
            continue
        extra = set(table) - set(keys)
        if extra:
            raise EnvelopeConfigError(f"{origin}: [{section}] has unknown keys {sorted(extra)}")
        for key, field_name in keys.items():
            if key not in table:
                raise EnvelopeConfigError(f"{origin}: [{section}] is missing {key}")
            value = table[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise EnvelopeConfigError(f"{origin}: [{section}] {key} must be a number, got {value!r}")
            values[field_name] = math.radians(value) if key.endswith(("_deg", "_deg_s")) else float(value)
    try:
        return EnvelopeConfig(**values)
    except EnvelopeConfigError as exc:
        raise EnvelopeConfigError(f"{origin}: {exc}") from None


def load_envelope(path: str | Path | None = None) -> EnvelopeConfig:
    """Load and validate an envelope file (the packaged default when ``path`` is None).

    Raises:
        EnvelopeConfigError: unreadable, not TOML, or invalid.
    """
    if path is None:
        text, origin = resources.files("hil.data").joinpath("envelope.toml").read_text(), "<default envelope>"
    else:
        origin = str(path)
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as exc:
            raise EnvelopeConfigError(f"cannot read envelope file {origin}: {exc}") from exc
    try:
        document = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise EnvelopeConfigError(f"{origin}: not valid TOML: {exc}") from exc
    return parse_envelope(document, origin)


def tightened_by(base: EnvelopeConfig, spec: Any) -> EnvelopeConfig:
    """The base config with a scenario's limits applied (a scenario can only tighten, never widen).

    ``spec`` has a scenario envelope's fields: ``max_depth_m``, ``max_pitch_rad``, ``max_roll_rad``,
    ``max_heading_change_rad``, ``geofence_min_m``/``geofence_max_m`` ((north, east, down) m) and
    ``max_duration_s``. The soft depth limit is put 20 % (at least 1 m) above the hard one. A box
    geofence is intersected with the scenario's box; a polygon geofence is kept unchanged.

    Raises:
        EnvelopeConfigError: the result is inconsistent.
    """
    hard = min(base.hard_max_depth_m, spec.max_depth_m, spec.geofence_max_m[2])
    soft = min(base.soft_max_depth_m, hard - max(1.0, 0.2 * hard))
    n0, e0 = spec.geofence_min_m[0], spec.geofence_min_m[1]
    n1, e1 = spec.geofence_max_m[0], spec.geofence_max_m[1]
    fence = base.geofence_polygon_ne
    norths, easts = [p[0] for p in fence], [p[1] for p in fence]
    is_box = len(fence) == 4 and len(set(norths)) == 2 and len(set(easts)) == 2
    if is_box:
        # Intersect the two boxes: the scenario can shrink the fence, never move it outwards.
        n0, n1 = max(n0, min(norths)), min(n1, max(norths))
        e0, e1 = max(e0, min(easts)), min(e1, max(easts))
        if not (n0 < n1 and e0 < e1):
            raise EnvelopeConfigError("the scenario's geofence does not overlap the envelope's")
        polygon = ((n0, e0), (n1, e0), (n1, e1), (n0, e1))
    else:
        polygon = fence  # a surveyed polygon stays as it is: the scenario box is not applied to it
    return base.with_limits(
        hard_max_depth_m=hard,
        soft_max_depth_m=soft,
        recovery_hysteresis_m=min(base.recovery_hysteresis_m, 0.5 * soft),
        max_pitch_rad=min(base.max_pitch_rad, spec.max_pitch_rad),
        max_roll_rad=min(base.max_roll_rad, spec.max_roll_rad),
        max_heading_change_rad=min(base.max_heading_change_rad, spec.max_heading_change_rad),
        geofence_polygon_ne=polygon,
        max_duration_s=min(base.max_duration_s, spec.max_duration_s),
    )
