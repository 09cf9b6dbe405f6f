"""Scenario files: load and validate a TOML scenario into frozen dataclasses.

A scenario is one of the paper's tasks (``waypoint``, ``depth``, ``depth3``, ``path`` in
``hil/scenarios/``) or a user's copy of one. Angles are written in degrees in the files (keys
ending ``_deg``) and held in radians here (``_rad``); every other key names its unit. PID loop
limits (``out_min``/``out_max``) are in the loop's output unit (rpm, rad, N, N m).

Every problem is reported as a :class:`ScenarioError` naming the file, the ``[section].key``
and what was expected: unknown keys or sections, wrong types, missing fields, and values that
contradict each other (a target outside the geofence, a stop radius above the switch radius).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path as FsPath
from types import MappingProxyType
from typing import Any

from firmware_iface.limits import MAX_FIN_ANGLE_RAD, MAX_PROPELLER_RPM
from hil.control.actuation import ActuatorMap
from hil.control.errors import ControllerConfigError
from hil.control.pid import PidGains
from hil.guidance.errors import GuidanceError
from hil.guidance.los import LosGains
from hil.guidance.paths import Helix, LinearRamp, TimedPath

Point = tuple[float, float, float]
KINDS = ("waypoint", "depth", "path")
STATE_NAMES = {
    "waypoint": ("e_psi", "e_theta", "e_u", "e_z"),
    "depth": ("e_psi", "e_theta", "e_u", "e_z"),
    "path": ("e_mu", "e_upsilon", "e_chi", "e_psi", "e_theta"),
}
"""Policy-state names each kind's guidance provides (``WaypointReference``/``LosReference.errors``)."""
ACTION_NAMES = ("propeller_rpm", "rudder_rad", "elevator_rad", "thrust_n", "pitch_moment_nm", "yaw_moment_nm")
REQUIRED_LOOPS = {
    "waypoint": ("speed", "heading", "pitch"),
    "depth": ("speed", "heading", "pitch", "depth"),
    "path": ("speed", "elevation", "azimuth"),
}
_MISSING = object()


class ScenarioError(ValueError):
    """A scenario file is missing, unreadable, or has a bad, missing, unknown or inconsistent value."""


@dataclass(frozen=True)
class StartSpec:
    """Initial state: eta = [x, y, z, phi, theta, psi] (m, rad), nu (m/s, rad/s), position variance (m^2)."""

    eta: tuple[float, ...]
    nu: tuple[float, ...]
    position_variance_m2: float


@dataclass(frozen=True)
class WaypointSpec:
    """Test targets (m), desired surge (m/s), switch/stop radii (m), optional depth to hold (m)."""

    targets_m: tuple[Point, ...]
    desired_surge_m_s: float
    switch_radius_m: float
    stop_radius_m: float
    hold_depth_m: float | None


@dataclass(frozen=True)
class PathSpec:
    """The path-tracking reference: a helix with a linear ramp w(t), over ``duration_s`` (s)."""

    helix: Helix
    ramp: LinearRamp
    duration_s: float

    def timed_path(self) -> TimedPath:
        """The helix with its time law."""
        return TimedPath(self.helix, self.ramp)


@dataclass(frozen=True)
class LosSpec:
    """LOS gains and the cap on the desired speed (m/s)."""

    gains: LosGains
    max_speed_m_s: float


@dataclass(frozen=True)
class TrainingSpec:
    """Learning episodes: length (s) and, for waypoint kinds, the training targets (m)."""

    duration_s: float
    targets_m: tuple[Point, ...]


@dataclass(frozen=True)
class EnvelopeSpec:
    """Safety envelope limits (m, rad, s); ``max_heading_change_rad`` bounds |psi(t) - psi(0)| unwrapped."""

    max_depth_m: float
    max_pitch_rad: float
    max_roll_rad: float
    max_heading_change_rad: float
    geofence_min_m: Point
    geofence_max_m: Point
    max_duration_s: float

    def contains(self, p: Point) -> bool:
        """True when p lies inside the geofence box."""
        return all(lo <= v <= hi for lo, v, hi in zip(self.geofence_min_m, p, self.geofence_max_m))


@dataclass(frozen=True)
class PolicySpec:
    """What PILCO learns: state error names, actions and their limits, saturating-cost target and
    diagonal weights (1/unit^2 of each state), and the sparse-GP size limit (points)."""

    state_names: tuple[str, ...]
    actions: tuple[str, ...]
    action_min: tuple[float, ...]
    action_max: tuple[float, ...]
    cost_target: tuple[float, ...]
    cost_weights: tuple[float, ...]
    sparse_gp_limit: int


@dataclass(frozen=True)
class ControllerSpec:
    """Baseline PID loops by name, feed-forward coefficients by name, actuator conversion."""

    loops: Mapping[str, PidGains]
    feedforward: Mapping[str, float]
    actuators: ActuatorMap


@dataclass(frozen=True)
class Scenario:
    """One validated scenario. ``waypoints`` is set for kinds waypoint/depth, ``path``/``los`` for path."""

    name: str
    kind: str
    description: str
    source: str
    control_rate_hz: float
    noise_variance: float
    start: StartSpec
    training: TrainingSpec
    envelope: EnvelopeSpec
    policy: PolicySpec
    controller: ControllerSpec
    waypoints: WaypointSpec | None = None
    path: PathSpec | None = None
    los: LosSpec | None = None

    @property
    def dt_s(self) -> float:
        """Control period 1 / control_rate_hz, s."""
        return 1.0 / self.control_rate_hz

    def targets(self, phase: str = "test") -> tuple[Point, ...]:
        """Targets of ``phase`` ("test" or "train"); empty for a path scenario.

        Raises:
            ScenarioError: an unknown phase.
        """
        if phase not in ("test", "train"):
            raise ScenarioError(f"phase must be 'test' or 'train', got {phase!r}")
        if self.waypoints is None:
            return ()
        return self.training.targets_m if phase == "train" else self.waypoints.targets_m


class _Section:
    """A TOML table being read: typed getters, and ``close`` reports keys nobody asked for."""

    def __init__(self, data: Any, where: str, source: str) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(f"{source}: {where} must be a table, got {type(data).__name__}")
        self.data, self.where, self.source = data, where, source
        self.used: set[str] = set()

    def fail(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(f"{self.source}: {self.where}.{key}: {message}")

    def raw(self, key: str, default: Any = _MISSING) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is _MISSING:
                raise ScenarioError(f"{self.source}: {self.where}: missing required key '{key}'")
            return default
        return self.data[key]

    def has(self, key: str) -> bool:
        return key in self.data

    def num(self, key: str, default: Any = _MISSING, *, lo: float | None = None, positive: bool = False) -> float:
        value = self.raw(key, default)
        if value is None and default is None:
            return None  # type: ignore[return-value]
        value = self._as_float(key, value)
        if positive and not value > 0.0:
            raise self.fail(key, f"must be > 0, got {value}")
        if lo is not None and value < lo:
            raise self.fail(key, f"must be >= {lo}, got {value}")
        return value

    def _as_float(self, key: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {type(value).__name__} {value!r}")
        if not math.isfinite(value):
            raise self.fail(key, f"must be finite, got {value}")
        return float(value)

    def text(self, key: str, default: Any = _MISSING, choices: tuple[str, ...] | None = None) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.fail(key, f"expected a string, got {type(value).__name__} {value!r}")
        if choices is not None and value not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}; got {value!r}")
        return value

    def integer(self, key: str, *, lo: int = 1) -> int:
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {type(value).__name__} {value!r}")
        if value < lo:
            raise self.fail(key, f"must be >= {lo}, got {value}")
        return value

    def vector(self, key: str, n: int | None = None, default: Any = _MISSING) -> tuple[float, ...]:
        value = self.raw(key, default)
        if not isinstance(value, list):
            raise self.fail(key, f"expected a list of numbers, got {type(value).__name__} {value!r}")
        if n is not None and len(value) != n:
            raise self.fail(key, f"expected {n} numbers, got {len(value)}")
        return tuple(self._as_float(f"{key}[{i}]", v) for i, v in enumerate(value))

    def points(self, key: str, default: Any = _MISSING) -> tuple[Point, ...]:
        value = self.raw(key, default)
        if not isinstance(value, list):
            raise self.fail(key, f"expected a list of [x, y, z] points, got {type(value).__name__}")
        out: list[Point] = []
        for i, p in enumerate(value):
            if not isinstance(p, list) or len(p) != 3:
                raise self.fail(f"{key}[{i}]", f"expected [x, y, z], got {p!r}")
            x, y, z = (self._as_float(f"{key}[{i}]", v) for v in p)
            out.append((x, y, z))
        return tuple(out)

    def names(self, key: str, allowed: tuple[str, ...]) -> tuple[str, ...]:
        value = self.raw(key)
        if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
            raise self.fail(key, f"expected a non-empty list of strings, got {value!r}")
        for v in value:
            if v not in allowed:
                raise self.fail(key, f"unknown name {v!r} (allowed: {', '.join(allowed)})")
        if len(set(value)) != len(value):
            raise self.fail(key, f"names repeat: {value!r}")
        return tuple(value)

    def sub(self, key: str, required: bool = True) -> _Section | None:
        if not required and key not in self.data:
            self.used.add(key)
            return None
        where = f"[{key}]" if not self.where else f"{self.where[:-1]}.{key}]"
        return _Section(self.raw(key), where, self.source)

    def close(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            known = ", ".join(sorted(self.used)) or "none"
            raise ScenarioError(
                f"{self.source}: {self.where or 'top level'}: unknown key(s) {', '.join(unknown)} (known: {known})"
            )


def _read_start(sec: _Section) -> StartSpec:
    pos = sec.vector("position_m", 3)
    att = tuple(math.radians(a) for a in sec.vector("attitude_deg", 3))
    vel = sec.vector("velocity_m_s", 3, default=[0.0, 0.0, 0.0])
    rates = tuple(math.radians(a) for a in sec.vector("rates_deg_s", 3, default=[0.0, 0.0, 0.0]))
    spec = StartSpec(pos + att, vel + rates, sec.num("position_variance_m2", lo=0.0))
    sec.close()
    return spec


def _read_loops(sec: _Section) -> dict[str, PidGains]:
    loops = {}
    for name in sorted(sec.data):
        loop = sec.sub(name)
        assert loop is not None
        try:
            loops[name] = PidGains(
                kp=loop.num("kp"), ki=loop.num("ki", 0.0), kd=loop.num("kd", 0.0),
                out_min=loop.num("out_min"), out_max=loop.num("out_max"),
                d_filter_s=loop.num("d_filter_s", 0.0),
            )  # fmt: skip
        except ControllerConfigError as exc:
            raise ScenarioError(f"{loop.source}: {loop.where}: {exc}") from exc
        loop.close()
    return loops


def _read_controller(sec: _Section, kind: str) -> ControllerSpec:
    fin_limit = math.radians(sec.num("fin_limit_deg", positive=True))
    if fin_limit > MAX_FIN_ANGLE_RAD + 1e-12:
        raise sec.fail("fin_limit_deg", f"exceeds the protocol's {math.degrees(MAX_FIN_ANGLE_RAD):g} deg")
    act = sec.sub("actuators")
    ff = sec.sub("feedforward", required=False)
    loops_sec = sec.sub("loops")
    assert act is not None and loops_sec is not None
    try:
        actuators = ActuatorMap(
            kt_n_per_rps2=act.num("kt_n_per_rps2", positive=True),
            n_uudr_nm_per_rad=act.num("n_uudr_nm_per_rad"),
            m_uuds_nm_per_rad=act.num("m_uuds_nm_per_rad"),
            min_fin_speed_m_s=act.num("min_fin_speed_m_s", positive=True),
            fin_limit_rad=fin_limit,
            max_rpm=act.num("max_rpm", MAX_PROPELLER_RPM, positive=True),
        )
    except ControllerConfigError as exc:
        raise ScenarioError(f"{act.source}: {act.where}: {exc}") from exc
    act.close()
    feedforward = {k: ff.num(k) for k in sorted(ff.data)} if ff is not None else {}
    loops = _read_loops(loops_sec)
    missing = [name for name in REQUIRED_LOOPS[kind] if name not in loops]
    if missing:
        raise ScenarioError(f"{sec.source}: [controller.loops]: a {kind} scenario needs loop(s) {', '.join(missing)}")
    sec.close()
    return ControllerSpec(MappingProxyType(loops), MappingProxyType(feedforward), actuators)


def _read_policy(sec: _Section, kind: str) -> PolicySpec:
    state = sec.names("state", STATE_NAMES[kind])
    actions = sec.names("actions", ACTION_NAMES)
    spec = PolicySpec(
        state_names=state, actions=actions,
        action_min=sec.vector("action_min", len(actions)), action_max=sec.vector("action_max", len(actions)),
        cost_target=sec.vector("cost_target", len(state)), cost_weights=sec.vector("cost_weights", len(state)),
        sparse_gp_limit=sec.integer("sparse_gp_limit"),
    )  # fmt: skip
    sec.close()
    fin_max = math.degrees(MAX_FIN_ANGLE_RAD)
    for name, lo, hi in zip(actions, spec.action_min, spec.action_max):
        if not lo < hi:
            raise sec.fail("action_min", f"{name}: need action_min < action_max, got {lo} >= {hi}")
        if name == "propeller_rpm" and not (0.0 <= lo and hi <= MAX_PROPELLER_RPM):
            raise sec.fail("action_max", f"propeller_rpm limits must lie in 0..{MAX_PROPELLER_RPM:g}")
        if name.endswith("_rad") and max(abs(lo), abs(hi)) > MAX_FIN_ANGLE_RAD + 1e-12:
            raise sec.fail("action_max", f"{name} limits exceed the protocol's {fin_max:g} deg")
    if any(w < 0.0 for w in spec.cost_weights):
        raise sec.fail("cost_weights", "weights must be >= 0")
    return spec


def _read_envelope(sec: _Section) -> EnvelopeSpec:
    spec = EnvelopeSpec(
        max_depth_m=sec.num("max_depth_m", positive=True),
        max_pitch_rad=math.radians(sec.num("max_pitch_deg", positive=True)),
        max_roll_rad=math.radians(sec.num("max_roll_deg", positive=True)),
        max_heading_change_rad=math.radians(sec.num("max_heading_change_deg", positive=True)),
        geofence_min_m=sec.vector("geofence_min_m", 3),  # type: ignore[arg-type]
        geofence_max_m=sec.vector("geofence_max_m", 3),  # type: ignore[arg-type]
        max_duration_s=sec.num("max_duration_s", positive=True),
    )
    if not all(lo < hi for lo, hi in zip(spec.geofence_min_m, spec.geofence_max_m)):
        raise sec.fail("geofence_min_m", "must be below geofence_max_m on every axis")
    sec.close()
    return spec


def _read_path(top: _Section) -> tuple[PathSpec, LosSpec]:
    sec, los = top.sub("path"), top.sub("los")
    assert sec is not None and los is not None
    try:
        sec.text("type", choices=("helix",))
        helix = Helix(
            radius_m=sec.num("radius_m", positive=True), omega_rad=sec.num("omega_rad"),
            z0_m=sec.num("z0_m"), dz_dw_m=sec.num("dz_dw_m"),
            center_m=sec.vector("center_m", 2, default=[0.0, 0.0]),  # type: ignore[arg-type]
        )  # fmt: skip
        ramp = LinearRamp(sec.num("ramp_slope_per_s", positive=True), sec.num("w0", 0.0))
        path = PathSpec(helix, ramp, sec.num("duration_s", positive=True))
        gains = LosGains(
            k_x=los.num("k_x", lo=0.0), k_y=los.num("k_y", lo=0.0), k_z=los.num("k_z", lo=0.0),
            delta_y_m=los.num("delta_y_m", positive=True), delta_z_m=los.num("delta_z_m", positive=True),
            steering=los.text("steering", "atan", choices=("atan", "tanh")),
        )  # fmt: skip
        spec = LosSpec(gains, los.num("max_speed_m_s", positive=True))
    except GuidanceError as exc:
        raise ScenarioError(f"{sec.source}: [path]/[los]: {exc}") from exc
    sec.close()
    los.close()
    return path, spec


def _read_waypoints(sec: _Section) -> WaypointSpec:
    spec = WaypointSpec(
        targets_m=sec.points("targets_m"),
        desired_surge_m_s=sec.num("desired_surge_m_s", positive=True),
        switch_radius_m=sec.num("switch_radius_m", positive=True),
        stop_radius_m=sec.num("stop_radius_m", positive=True),
        hold_depth_m=sec.num("hold_depth_m", None),
    )
    if not spec.targets_m:
        raise sec.fail("targets_m", "needs at least one target")
    if spec.stop_radius_m > spec.switch_radius_m:
        raise sec.fail("stop_radius_m", f"{spec.stop_radius_m} exceeds switch_radius_m {spec.switch_radius_m}")
    sec.close()
    return spec


def _check_consistency(sc: Scenario) -> None:
    env, src = sc.envelope, sc.source
    start = sc.start.eta[:3]
    if not env.contains(start):  # type: ignore[arg-type]
        raise ScenarioError(f"{src}: [start].position_m {start} lies outside the geofence")
    if sc.training.duration_s > env.max_duration_s:
        raise ScenarioError(f"{src}: [training].duration_s exceeds [envelope].max_duration_s")
    if sc.path is not None and sc.path.duration_s > env.max_duration_s:
        raise ScenarioError(f"{src}: [path].duration_s exceeds [envelope].max_duration_s")
    for where, points in (("[guidance].targets_m", sc.targets("test")), ("[training].targets_m", sc.targets("train"))):
        for p in points:
            if not env.contains(p) or p[2] > env.max_depth_m:
                raise ScenarioError(f"{src}: {where}: target {list(p)} lies outside the geofence or below max_depth_m")
    hold = sc.waypoints.hold_depth_m if sc.waypoints is not None else None
    if hold is not None and not 0.0 <= hold <= env.max_depth_m:
        raise ScenarioError(f"{src}: [guidance].hold_depth_m {hold} outside 0..max_depth_m")


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Validate parsed TOML ``data`` into a :class:`Scenario` (``source`` names it in errors).

    Raises:
        ScenarioError: any unknown, missing, mistyped or inconsistent value.
    """
    top = _Section(data, "", source)
    head = top.sub("scenario")
    assert head is not None
    kind = head.text("kind", choices=KINDS)
    name, description = head.text("name"), head.text("description", "")
    rate, noise = head.num("control_rate_hz", positive=True), head.num("noise_variance", lo=0.0)
    head.close()
    start = _read_start(top.sub("start"))  # type: ignore[arg-type]
    waypoints = path = los = None
    if kind == "path":
        path, los = _read_path(top)
    else:
        waypoints = _read_waypoints(top.sub("guidance"))  # type: ignore[arg-type]
    train = top.sub("training")
    assert train is not None
    targets = train.points("targets_m") if kind != "path" else ()
    if kind != "path" and not targets:
        raise train.fail("targets_m", "needs at least one target")
    training = TrainingSpec(train.num("duration_s", positive=True), targets)
    train.close()
    envelope = _read_envelope(top.sub("envelope"))  # type: ignore[arg-type]
    policy = _read_policy(top.sub("policy"), kind)  # type: ignore[arg-type]
    controller = _read_controller(top.sub("controller"), kind)  # type: ignore[arg-type]
    top.close()
    sc = Scenario(name, kind, description, source, rate, noise, start, training, envelope, policy,
                  controller, waypoints, path, los)  # fmt: skip
    _check_consistency(sc)
    return sc


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``hil/scenarios``."""
    folder = resources.files("hil") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | FsPath) -> Scenario:
    """Load a shipped scenario by name (``"waypoint"``) or any TOML file by path.

    Raises:
        ScenarioError: no such scenario or file, invalid TOML, or invalid content.
    """
    text_name = str(name_or_path)
    if isinstance(name_or_path, str) and not text_name.endswith(".toml") and "/" not in text_name:
        if text_name not in list_scenarios():
            raise ScenarioError(f"unknown scenario {text_name!r} (shipped: {', '.join(list_scenarios())})")
        resource = resources.files("hil") / "scenarios" / f"{text_name}.toml"
        source, raw = f"{text_name}.toml", resource.read_text(encoding="utf-8")
    else:
        path = FsPath(name_or_path)
        try:
            raw = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise ScenarioError(f"cannot read scenario file {path}: {exc.strerror or exc}") from exc
        source = str(path)
    try:
        data = tomllib.loads(raw)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{source}: invalid TOML: {exc}") from exc
    return scenario_from_dict(data, source)
