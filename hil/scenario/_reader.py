"""Typed reading of scenario TOML tables into the dataclasses of :mod:`hil.scenario.types`.

:class:`Section` wraps one table: typed getters that raise :class:`ScenarioError` naming the
file and ``[section].key``, and ``close`` to reject keys nobody asked for. The ``_read_*``
helpers read one common section each and check the values within it; a task kind reads its own
sections with :class:`Section` too (``hil.scenario.kinds``).
"""

from __future__ import annotations

import math
from types import MappingProxyType
from typing import Any

from firmware_iface.limits import MAX_FIN_ANGLE_RAD, MAX_PROPELLER_RPM
from hil.control.actuation import ActuatorMap
from hil.control.errors import ControllerConfigError
from hil.control.pid import PidGains
from hil.scenario.recipe import RECIPE_FIELDS, Recipe, field_type
from hil.scenario.types import (
    ACTION_NAMES,
    ControllerSpec,
    EnvelopeSpec,
    PaperResults,
    Point,
    PolicySpec,
    ScenarioError,
    StartSpec,
)

_MISSING = object()


class Section:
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

    def flag(self, key: str, default: Any = _MISSING) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, got {type(value).__name__} {value!r}")
        return value

    def integer(self, key: str, *, lo: int = 1, default: Any = _MISSING) -> int:
        value = self.raw(key, default)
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

    def sub(self, key: str, required: bool = True) -> Section | None:
        if not required and key not in self.data:
            self.used.add(key)
            return None
        where = f"[{key}]" if not self.where else f"{self.where[:-1]}.{key}]"
        return Section(self.raw(key), where, self.source)

    def close(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            known = ", ".join(sorted(self.used)) or "none"
            raise ScenarioError(
                f"{self.source}: {self.where or 'top level'}: unknown key(s) {', '.join(unknown)} (known: {known})"
            )


def _read_start(sec: Section) -> StartSpec:
    pos = sec.vector("position_m", 3)
    att = tuple(math.radians(a) for a in sec.vector("attitude_deg", 3))
    vel = sec.vector("velocity_m_s", 3, default=[0.0, 0.0, 0.0])
    rates = tuple(math.radians(a) for a in sec.vector("rates_deg_s", 3, default=[0.0, 0.0, 0.0]))
    spec = StartSpec(pos + att, vel + rates, sec.num("position_variance_m2", lo=0.0),
                     math.radians(sec.num("heading_sd_deg", 0.0, lo=0.0)))
    sec.close()
    return spec


def _read_loops(sec: Section) -> dict[str, PidGains]:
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


def _read_controller(sec: Section, kind: str, required_loops: tuple[str, ...]) -> ControllerSpec:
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
    missing = [name for name in required_loops if name not in loops]
    if missing:
        raise ScenarioError(f"{sec.source}: [controller.loops]: a {kind} scenario needs loop(s) {', '.join(missing)}")
    sec.close()
    return ControllerSpec(MappingProxyType(loops), MappingProxyType(feedforward), actuators)


EXTRA_STATE_NAMES = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
"""Navigation-state fields a [policy] extra_state may name (besides ``prev.<action>``, ``lag.<action>``
and ``int.<state>``, the integral of a policy-state error)."""


def _read_bias_limit(sec: Section, n_actions: int) -> tuple[tuple[float, float], ...]:
    """``bias_limit_deg``, as one (low, high) pair per action, rad.

    One entry for every action or one per action; each a limit L in 0..90 (the bias in [-L, L]) or a
    [low, high] pair within -90..90 (deg of the squash's phase).
    """
    value = sec.raw("bias_limit_deg")
    values = value if isinstance(value, list) else [value]

    def number(v: Any) -> bool:
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    def pair(v: Any) -> bool:
        return isinstance(v, list) and len(v) == 2 and all(number(x) for x in v)

    if len(values) not in (1, n_actions) or not all(number(v) or pair(v) for v in values):
        raise sec.fail("bias_limit_deg", f"expected a number or {n_actions} entries (numbers or [low, high] pairs), got {value!r}")
    out = []
    for v in values:
        if number(v) and not 0.0 <= v <= 90.0:
            raise sec.fail("bias_limit_deg", f"each limit must lie in 0..90 (the squash's peak), got {value!r}")
        if pair(v) and not -90.0 <= v[0] <= v[1] <= 90.0:
            raise sec.fail("bias_limit_deg", f"each [low, high] must satisfy -90 <= low <= high <= 90, got {value!r}")
        low, high = (-float(v), float(v)) if number(v) else (float(v[0]), float(v[1]))
        out.append((math.radians(low), math.radians(high)))
    return tuple(out) * (n_actions if len(values) == 1 else 1)


def _table(sec: Section, key: str, entries: str) -> dict[str, Any]:
    """The non-empty TOML table at ``key`` (its entries described as ``entries`` in the error)."""
    value = sec.raw(key)
    if not isinstance(value, dict) or not value:
        raise sec.fail(key, f"expected a table of {entries}, got {value!r}")
    return value


def _read_channels(sec: Section, actions: tuple[str, ...], allowed: tuple[str, ...]
                   ) -> tuple[tuple[tuple[str, tuple[str, ...]], ...], tuple[tuple[str, str, int], ...]]:
    """``channels = {action = [input names]}``: the inputs each named action's gains may use, and
    the gains held to a sign: a name written ``+name`` (gain >= 0) or ``-name`` (gain <= 0)."""
    out, signs = [], []
    for action, names in _table(sec, "channels", "action = [input names]").items():
        if action not in actions:
            raise sec.fail("channels", f"unknown action {action!r} (actions: {', '.join(actions)})")
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise sec.fail("channels", f"{action}: expected a non-empty list of input names, got {names!r}")
        split = [(n[0], n[1:]) if n[:1] in "+-" else ("", n) for n in names]
        unknown = [n for n, (_, bare) in zip(names, split) if bare not in allowed]
        if unknown:
            raise sec.fail("channels", f"{action}: unknown input(s) {', '.join(map(repr, unknown))}")
        if len({bare for _, bare in split}) < len(split):
            raise sec.fail("channels", f"{action}: an input is named twice in {names!r}")
        out.append((action, tuple(bare for _, bare in split)))
        signs += [(action, bare, 1 if sign == "+" else -1) for sign, bare in split if sign]
    return tuple(out), tuple(signs)


def _read_input_bounds(sec: Section, allowed: tuple[str, ...]) -> tuple[tuple[str, float], ...]:
    """``input_bounds = {input name = bound}``: the policy sees ``b sin(clip(x / b, -pi/2, pi/2))``."""
    out = []
    for name, bound in _table(sec, "input_bounds", "input name = bound").items():
        if name not in allowed:
            raise sec.fail("input_bounds", f"unknown input {name!r}")
        b = sec._as_float(f"input_bounds.{name}", bound)
        if not (math.isfinite(b) and b > 0.0):
            raise sec.fail("input_bounds", f"{name}: the bound must be a positive number, got {bound!r}")
        out.append((name, b))
    return tuple(out)


def _read_navigation_error(sec: Section, allowed: tuple[str, ...]) -> tuple[tuple[str, float, float], ...]:
    """``navigation_error = {input name = [sd, correlation time s]}``: the navigation filter's error
    on a policy input, which the rollouts add to what the policy sees as a lasting (AR(1)) error."""
    out = []
    for name, value in _table(sec, "navigation_error", "input name = [sd, correlation time s]").items():
        if name not in allowed:
            raise sec.fail("navigation_error", f"unknown input {name!r}")
        ok = isinstance(value, list) and len(value) == 2 and all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                                               for v in value)
        if not ok or not all(math.isfinite(v) and v > 0.0 for v in value):
            raise sec.fail("navigation_error", f"{name}: expected [sd, correlation time s], both positive, got {value!r}")
        out.append((name, float(value[0]), float(value[1])))
    return tuple(out)


def _read_policy(sec: Section, guidance_states: tuple[str, ...]) -> PolicySpec:
    state = sec.names("state", guidance_states)
    actions = sec.names("actions", ACTION_NAMES)
    memory = tuple(f"{memory}.{a}" for memory in ("prev", "lag") for a in actions) + tuple(f"int.{n}" for n in state)
    channels = _read_channels(sec, actions, state + EXTRA_STATE_NAMES + memory) if sec.has("channels") else None
    spec = PolicySpec(
        state_names=state, actions=actions,
        action_min=sec.vector("action_min", len(actions)), action_max=sec.vector("action_max", len(actions)),
        cost_target=sec.vector("cost_target", len(state)), cost_weights=sec.vector("cost_weights", len(state)),
        sparse_gp_limit=sec.integer("sparse_gp_limit"),
        policy_kind=sec.text("policy_kind", "rbf", choices=("rbf", "linear")),
        inducing_points=sec.integer("inducing_points", default=200),
        smoothing_s=sec.num("smoothing_s", 1.5, lo=0.0),
        extra_state=sec.names("extra_state", EXTRA_STATE_NAMES + memory) if sec.has("extra_state") else None,
        policy_inputs=sec.names("policy_inputs", state + EXTRA_STATE_NAMES + memory) if sec.has("policy_inputs") else None,
        action_lag_s=sec.num("action_lag_s", 1.0, positive=True),
        bias_limit_rad=_read_bias_limit(sec, len(actions)) if sec.has("bias_limit_deg") else None,
        policy_squash=sec.text("policy_squash", "sin", choices=("sin", "sat", "sin_clip")),
        channels=channels[0] if channels else None,
        gain_signs=channels[1] if channels else (),
        cost_widths=_read_cost_widths(sec, len(state)),
        input_bounds=_read_input_bounds(sec, state + EXTRA_STATE_NAMES + memory) if sec.has("input_bounds") else None,
        navigation_error=(_read_navigation_error(sec, state + EXTRA_STATE_NAMES) if sec.has("navigation_error")
                          else ()),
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
    if spec.channels is not None and spec.policy_kind != "linear":
        raise sec.fail("channels", "channels restrict a linear policy's gains: they need policy_kind = \"linear\"")
    if any(w < 0.0 for w in spec.cost_weights):
        raise sec.fail("cost_weights", "weights must be >= 0")
    return spec


def _read_cost_widths(sec: Section, n_state: int) -> tuple[float | tuple[float, ...], ...]:
    """``cost_widths``: the cost's scale mixture, each width a number or one number per state."""
    value = sec.raw("cost_widths", [1.0])
    entries = value if isinstance(value, list) else [value]
    out: list[float | tuple[float, ...]] = []
    for k, w in enumerate(entries):
        if isinstance(w, list):
            if len(w) != n_state:
                raise sec.fail("cost_widths", f"width {k}: expected {n_state} numbers (one per state), got {len(w)}")
            out.append(tuple(sec._as_float(f"cost_widths[{k}][{i}]", v) for i, v in enumerate(w)))
        else:
            out.append(sec._as_float(f"cost_widths[{k}]", w))
    if not out or not all(min(w if isinstance(w, tuple) else (w,)) > 0.0 for w in out):
        raise sec.fail("cost_widths", "need one or more widths, each > 0 (a number or one per state)")
    return tuple(out)


def _read_envelope(sec: Section) -> EnvelopeSpec:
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


def _read_recipe(sec: Section) -> Recipe:
    """The recipe knobs of ``[training]``, by field name (``hil.scenario.recipe``)."""
    values = {}
    for f in RECIPE_FIELDS:
        if not sec.has(f.name):
            continue
        meta, kind = f.metadata, field_type(f)
        if kind is bool:
            values[f.name] = sec.flag(f.name)
        elif kind is str:
            values[f.name] = sec.text(f.name, choices=meta["choices"])
        elif kind is int:
            values[f.name] = sec.integer(f.name, lo=int(meta["lo"] if meta["lo"] is not None else 1))
        else:
            value = sec.num(f.name, lo=meta["lo"])
            if meta["hi"] is not None and value > meta["hi"]:
                raise sec.fail(f.name, f"must be <= {meta['hi']}, got {value}")
            values[f.name] = value
    return Recipe(**values)


def _read_paper(sec: Section | None) -> PaperResults:
    """The optional ``[paper]`` section: the paper's PID and PILCO metric, and PILCO's episodes."""
    if sec is None:
        return PaperResults()
    paper = PaperResults(sec.num("pid", None), sec.num("pilco", None),
                         sec.integer("episodes", default=None) if sec.has("episodes") else None)
    sec.close()
    return paper
