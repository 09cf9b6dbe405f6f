"""Scenario validation and loading: a parsed TOML dict, a shipped scenario by name, or a file by path.

Shipped scenarios are the ``*.toml`` files in the ``hil/scenarios/`` package data directory.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path as FsPath
from typing import Any

from hil.scenario._reader import (
    Section,
    _read_controller,
    _read_envelope,
    _read_paper,
    _read_policy,
    _read_recipe,
    _read_start,
)
from hil.scenario.kinds import kind_names, task_kind
from hil.scenario.types import Scenario, ScenarioError, TrainingSpec


def _check_consistency(sc: Scenario) -> None:
    env, src = sc.envelope, sc.source
    start = sc.start.eta[:3]
    if not env.contains(start):  # type: ignore[arg-type]
        raise ScenarioError(f"{src}: [start].position_m {start} lies outside the geofence")
    if sc.training.duration_s > env.max_duration_s:
        raise ScenarioError(f"{src}: [training].duration_s exceeds [envelope].max_duration_s")
    sc.task.check(sc)


def _read_origin(head: Section) -> tuple[float, float] | None:
    """The optional geodetic origin of the NED frame (``origin_lat_deg``, ``origin_lon_deg``), deg."""
    lat, lon = head.num("origin_lat_deg", None), head.num("origin_lon_deg", None)
    if lat is None and lon is None:
        return None
    if lat is None or lon is None:
        raise head.fail("origin_lat_deg" if lat is None else "origin_lon_deg", "give both origin_lat_deg and origin_lon_deg")
    if not -89.0 <= lat <= 89.0:
        raise head.fail("origin_lat_deg", f"must be within -89..89, got {lat}")
    if not -180.0 <= lon <= 180.0:
        raise head.fail("origin_lon_deg", f"must be within -180..180, got {lon}")
    return lat, lon


def scenario_from_dict(data: dict[str, Any], source: str = "<dict>") -> Scenario:
    """Validate parsed TOML ``data`` into a :class:`Scenario` (``source`` names it in errors).

    Raises:
        ScenarioError: any unknown, missing, mistyped or inconsistent value.
    """
    top = Section(data, "", source)
    head = top.sub("scenario")
    assert head is not None
    task = task_kind(head.text("kind", choices=kind_names()))
    name, description = head.text("name"), head.text("description", "")
    rate, noise = head.num("control_rate_hz", positive=True), head.num("noise_variance", lo=0.0)
    origin = _read_origin(head)
    head.close()
    start = _read_start(top.sub("start"))  # type: ignore[arg-type]
    course = task.read_course(top)
    train = top.sub("training")
    assert train is not None
    targets = train.points("targets_m") if task.uses_targets else ()
    if task.uses_targets and not targets:
        raise train.fail("targets_m", "needs at least one target")
    training = TrainingSpec(train.num("duration_s", positive=True), targets, _read_recipe(train))
    train.close()
    envelope = _read_envelope(top.sub("envelope"))  # type: ignore[arg-type]
    policy = _read_policy(top.sub("policy"), task.guidance_states)  # type: ignore[arg-type]
    controller = _read_controller(top.sub("controller"), task.name, task.required_loops)  # type: ignore[arg-type]
    paper = _read_paper(top.sub("paper", required=False))
    top.close()
    sc = Scenario(name, task, description, source, rate, noise, start, training, envelope, policy,
                  controller, course, paper, origin)  # fmt: skip
    _check_consistency(sc)
    return sc


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped in ``hil/scenarios``."""
    folder = resources.files("hil") / "scenarios"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


@dataclass(frozen=True)
class _Located:
    """A scenario file found: its name in errors, its text, the folder its base paths start from
    (None for a shipped file: its base is another shipped name or a path from the working folder),
    and what identifies the file however it was spelt."""

    source: str
    text: str
    folder: FsPath | None
    identity: str


def _locate(name_or_path: str | FsPath, folder: FsPath | None) -> _Located:
    """A shipped scenario by name, or a file by path (relative to ``folder`` when one is given)."""
    text_name = str(name_or_path)
    if isinstance(name_or_path, str) and not text_name.endswith(".toml") and "/" not in text_name:
        if text_name not in list_scenarios():
            raise ScenarioError(f"unknown scenario {text_name!r} (shipped: {', '.join(list_scenarios())})")
        resource = resources.files("hil") / "scenarios" / f"{text_name}.toml"
        return _Located(f"{text_name}.toml", resource.read_text(encoding="utf-8"), None, f"shipped:{text_name}")
    path = FsPath(name_or_path)
    if folder is not None and not path.is_absolute():
        path = FsPath(os.path.normpath(folder / path))
    try:
        raw = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ScenarioError(f"cannot read scenario file {path}: {exc.strerror or exc}") from exc
    return _Located(str(path), raw, path.parent, str(path.resolve()))


def _merged(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``over`` on top: tables merge key by key, any other value replaces the base's."""
    out = dict(base)
    for key, value in over.items():
        both_tables = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = _merged(out[key], value) if both_tables else value
    return out


def _resolved(file: _Located, chain: tuple[_Located, ...]) -> dict[str, Any]:
    """The data of ``file`` with its bases merged in (``chain``: the files that led to it)."""
    try:
        data = tomllib.loads(file.text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{file.source}: invalid TOML: {exc}") from exc
    head = data.get("scenario")
    base = head.pop("base", None) if isinstance(head, dict) else None
    if base is None:
        return data
    where = f"{file.source}: [scenario].base"
    if not isinstance(base, str) or not base:
        raise ScenarioError(f"{where}: expected a scenario name or a file path, got {base!r}")
    try:
        below = _locate(base, file.folder)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None
    chain = (*chain, file)
    if below.identity in {f.identity for f in chain}:
        raise ScenarioError(f"{where}: a cycle, {' -> '.join(f.source for f in (*chain, below))}")
    return _merged(_resolved(below, chain), data)


def scenario_data(name_or_path: str | FsPath) -> tuple[dict[str, Any], str]:
    """The TOML data of a shipped scenario (by name) or a file (by path), and its source for errors.

    A file may start from another: ``[scenario] base = "depth"`` (a shipped scenario) or ``base =
    "other.toml"`` (a path, relative to this file's folder) takes every table of the base and puts
    this file's on top, key by key; a value that is not a table (an array, a number) replaces the
    base's. The data returned is complete, without ``base``.

    Raises:
        ScenarioError: no such scenario or file, invalid TOML, or a base that is missing or cyclic.
    """
    file = _locate(name_or_path, None)
    return _resolved(file, ()), file.source


def load_scenario(name_or_path: str | FsPath) -> Scenario:
    """Load a shipped scenario by name (``"waypoint"``) or any TOML file by path (see
    :func:`scenario_data` for a file that starts from another).

    Raises:
        ScenarioError: no such scenario or file, invalid TOML, or invalid content.
    """
    data, source = scenario_data(name_or_path)
    return scenario_from_dict(data, source)
