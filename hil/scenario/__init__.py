"""Scenario files: load and validate a TOML scenario into frozen dataclasses.

A scenario is one of the paper's tasks (``waypoint``, ``depth``, ``depth3``, ``path`` in
``hil/scenarios/``) or a user's copy of one. Angles are written in degrees in the files (keys
ending ``_deg``) and held in radians here (``_rad``); every other key names its unit. PID loop
limits (``out_min``/``out_max``) are in the loop's output unit (rpm, rad, N, N m).

Every problem is reported as a :class:`ScenarioError` naming the file, the ``[section].key``
and what was expected: unknown keys or sections, wrong types, missing fields, and values that
contradict each other (a target outside the geofence, a stop radius above the switch radius).

The package splits into :mod:`~hil.scenario.types` (the frozen dataclasses every kind shares),
:mod:`~hil.scenario.recipe` (the learning recipe's knobs), :mod:`~hil.scenario._reader` (the typed
TOML section reader), :mod:`~hil.scenario.kinds` (one module per task kind: its course, guidance,
baseline controllers, metrics and success test) and :mod:`~hil.scenario.loader` (validation,
consistency checks and loading by name or path, a file on top of a base).
"""

from __future__ import annotations

from hil.scenario.kinds import TaskKind, register, task_kind
from hil.scenario.loader import (
    list_scenarios,
    load_scenario,
    scenario_data,
    scenario_from_dict,
)
from hil.scenario.recipe import Recipe
from hil.scenario.types import Scenario, ScenarioError

__all__ = ["Recipe", "Scenario", "ScenarioError", "TaskKind", "list_scenarios", "load_scenario", "register",
           "scenario_data", "scenario_from_dict", "task_kind"]
