"""Baseline controllers: a PID, fin/propeller conversion, and one guidance+PID pair per scenario.

The factory (which needs :mod:`hil.scenario`) is imported lazily so that the scenario loader
can import this package's PID and actuator types without a cycle.
"""

from __future__ import annotations

from typing import Any

from hil.control.actuation import ActuatorMap
from hil.control.autopilot import Autopilot
from hil.control.base import Controller, NavState, StepClock
from hil.control.errors import ControlError, ControllerConfigError, ControlTimeError
from hil.control.pid import Pid, PidGains

__all__ = [
    "ActuatorMap",
    "Autopilot",
    "ControlError",
    "ControlTimeError",
    "Controller",
    "ControllerConfigError",
    "NavState",
    "Pid",
    "PidGains",
    "StepClock",
    "make_controller",
    "make_guidance",
]


def __getattr__(name: str) -> Any:
    if name in ("make_controller", "make_guidance", "CONTROLLER_KINDS"):
        from hil.control import factory

        return getattr(factory, name)
    raise AttributeError(f"module 'hil.control' has no attribute {name!r}")
