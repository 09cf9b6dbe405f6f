"""Scenario validation and loading: a parsed TOML dict, a shipped scenario by name, or a file by path.

Shipped scenarios are the ``*.toml`` files in the ``hil/scenarios/`` package data directory.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path as FsPath
from typing import Any

from hil.scenario._reader import (
    _read_controller,
    _read_envelope,
    _read_path,
    _read_policy,
    _read_start,
    _read_waypoints,
    _Section,
)
from hil.scenario.types import KINDS, Scenario, ScenarioError, TrainingSpec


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
    training = TrainingSpec(
        train.num("duration_s", positive=True), targets,
        exploration=train.text("exploration", "random", choices=("random", "pid")),
        limit_penalty=train.num("limit_penalty", None, lo=0.0),
        warm_start=train.text("warm_start", "last", choices=("last", "best")),
        policy_init=train.text("policy_init", "random", choices=("random", "pid")),
        breach_threshold=train.num("breach_threshold", None, lo=0.0),
        revive_saturated=train.flag("revive_saturated", False),
    )  # fmt: skip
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
