"""One error family for everything the vehicle interface raises (python-can's shape)."""

from __future__ import annotations


class FirmwareIfaceError(Exception):
    """Base of every error raised by :mod:`firmware_iface`."""


class MessageError(FirmwareIfaceError, ValueError):
    """A message field is non-finite, out of its protocol range, or of the wrong type."""


class LinkError(FirmwareIfaceError):
    """Base of the errors of a vehicle link."""


class LinkConfigError(LinkError, ValueError):
    """A link URL or link option is malformed or names an unknown transport."""


class LinkTimeout(LinkError, TimeoutError):
    """A bounded wait on the link (connect, ack, telemetry) ran out."""


class LinkLost(LinkError):
    """The peer stopped answering (no heartbeat within the loss timeout) or the bus went off."""


class CommandRefused(LinkError):
    """The vehicle answered a command with a rejection (e.g. arming refused)."""


class FrameError(LinkError):
    """A received frame or datagram is corrupt, stale or unsigned; it was dropped, never applied."""
