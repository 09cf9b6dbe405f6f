"""The command-line values of the Foxglove views: ``--foxglove [HOST:]PORT`` and ``--origin LAT,LON``."""

from __future__ import annotations

import ipaddress
import math
from dataclasses import dataclass

from hil.foxglove.errors import FoxgloveConfigError

DEFAULT_HOST = "127.0.0.1"


@dataclass(frozen=True)
class ServerAddress:
    """Where the live server binds. ``port`` 0 picks a free port."""

    host: str
    port: int

    @property
    def loopback(self) -> bool:
        """True when only this machine can connect."""
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:
            return False


def parse_server_address(text: str) -> ServerAddress:
    """``PORT``, ``HOST:PORT`` or ``[IPV6]:PORT`` -> :class:`ServerAddress` (host 127.0.0.1 by default:
    serving another interface must be asked for by name).

    Raises:
        FoxgloveConfigError: not of that form, or a port outside 0..65535.
    """
    raw = text.strip()
    host, sep, port_text = raw.rpartition(":")
    if not sep:
        host, port_text = DEFAULT_HOST, raw
    elif host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    elif ":" in host:
        raise FoxgloveConfigError(f"--foxglove {text!r}: write an IPv6 host in brackets, e.g. [::1]:8765")
    if not host:
        raise FoxgloveConfigError(f"--foxglove {text!r}: the host before ':' is empty (expected [HOST:]PORT)")
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise FoxgloveConfigError(f"--foxglove {text!r}: expected [HOST:]PORT with a port 0..65535")
    if any(c.isspace() for c in host):
        raise FoxgloveConfigError(f"--foxglove {text!r}: the host has white space")
    return ServerAddress(host, int(port_text))


@dataclass(frozen=True)
class GeoOrigin:
    """The geodetic point of the NED origin (deg, WGS-84)."""

    lat_deg: float
    lon_deg: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_deg) and -89.0 <= self.lat_deg <= 89.0):
            raise FoxgloveConfigError(f"origin latitude must be within -89..89 deg, got {self.lat_deg}")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise FoxgloveConfigError(f"origin longitude must be within -180..180 deg, got {self.lon_deg}")


def parse_origin(text: str) -> GeoOrigin:
    """``LAT,LON`` in degrees -> :class:`GeoOrigin`.

    Raises:
        FoxgloveConfigError: not two numbers, or out of range.
    """
    try:
        lat, lon = (float(v) for v in text.split(","))
    except ValueError:
        raise FoxgloveConfigError(f"--origin {text!r}: expected LAT,LON in degrees, e.g. -42.88,147.33") from None
    try:
        return GeoOrigin(lat, lon)
    except FoxgloveConfigError as exc:
        raise FoxgloveConfigError(f"--origin {text!r}: {exc}") from None
