"""What the MULLAYA firmware speaks: typed messages, the async link interface, its transports.

This package imports neither ``hil`` nor ``sim``.
"""

from firmware_iface.clock import Clock, MonotonicClock
from firmware_iface.errors import (
    CommandRefused,
    FirmwareIfaceError,
    FrameError,
    LinkConfigError,
    LinkError,
    LinkLost,
    LinkTimeout,
    MessageError,
)
from firmware_iface.link import Link, LinkHealth
from firmware_iface.messages import (
    TELEMETRY_FIELDS,
    ActuatorCommand,
    ArmState,
    Telemetry,
    VehicleStatus,
)
from firmware_iface.registry import open_link

__all__ = [
    "TELEMETRY_FIELDS",
    "ActuatorCommand",
    "ArmState",
    "Clock",
    "CommandRefused",
    "FirmwareIfaceError",
    "FrameError",
    "Link",
    "LinkConfigError",
    "LinkError",
    "LinkHealth",
    "LinkLost",
    "LinkTimeout",
    "MessageError",
    "MonotonicClock",
    "Telemetry",
    "VehicleStatus",
    "open_link",
]
