"""Baseline controllers: a PID, fin/propeller conversion, and one guidance+PID pair per task.

Which controller a scenario flies is its task kind's choice (``hil.scenario.kinds``).
"""

from __future__ import annotations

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
]

