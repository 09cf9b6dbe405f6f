"""The task kinds: one module each (``waypoint``, ``depth``, ``path``), found by name.

A module of this package that defines ``TASK`` (a :class:`~hil.scenario.kinds.base.TaskKind`)
is a kind; :func:`register` adds one from elsewhere (a plug-in, a test). docs/architecture.md,
"How to add a task kind".
"""

from __future__ import annotations

import importlib
import pkgutil

from hil.scenario.kinds.base import TaskKind
from hil.scenario.types import ScenarioError

_KINDS: dict[str, TaskKind] = {}
_DISCOVERED = False


def _discover() -> None:
    global _DISCOVERED
    if _DISCOVERED:
        return
    for info in pkgutil.iter_modules(__path__):
        task = getattr(importlib.import_module(f"{__name__}.{info.name}"), "TASK", None)
        if isinstance(task, TaskKind):
            _KINDS.setdefault(task.name, task)
    _DISCOVERED = True


def register(task: TaskKind) -> TaskKind:
    """Make ``task`` available as ``[scenario] kind = task.name`` (replacing a kind of that name)."""
    _discover()
    _KINDS[task.name] = task
    return task


def unregister(name: str) -> None:
    """Remove a registered kind (a test's throw-away kind)."""
    _KINDS.pop(name, None)


def task_kind(name: str) -> TaskKind:
    """The kind called ``name``.

    Raises:
        ScenarioError: no such kind.
    """
    _discover()
    try:
        return _KINDS[name]
    except KeyError:
        raise ScenarioError(f"unknown scenario kind {name!r} (known: {', '.join(kind_names())})") from None


def kind_names() -> tuple[str, ...]:
    """Every known kind's name, sorted."""
    _discover()
    return tuple(sorted(_KINDS))


def controller_names() -> tuple[str, ...]:
    """Every baseline controller some kind builds (``hil dive --controller``)."""
    _discover()
    return tuple(sorted({c for task in _KINDS.values() for c in task.controllers}))


__all__ = ["TaskKind", "controller_names", "kind_names", "register", "task_kind", "unregister"]
