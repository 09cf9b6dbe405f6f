"""NED offsets to latitude and longitude, for ``foxglove.LocationFix`` (the Map panel).

A local tangent plane on a sphere: a dive spans hundreds of metres, where the flat-earth error is
far below the map's resolution.
"""

from __future__ import annotations

import math
from typing import Any

from hil.foxglove.address import GeoOrigin

EARTH_RADIUS_M = 6_371_008.8
"""Mean earth radius (IUGG), m."""


def ned_to_geodetic(origin: GeoOrigin, north_m: float, east_m: float) -> tuple[float, float]:
    """(lat, lon) in degrees of the point ``north_m``, ``east_m`` from ``origin``."""
    lat = origin.lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = origin.lon_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(origin.lat_deg))))
    return lat, (lon + 180.0) % 360.0 - 180.0


def location_fix(origin: GeoOrigin, timestamp: dict[str, int], frame_id: str,
                 north_m: float, east_m: float, down_m: float) -> dict[str, Any]:
    """A ``foxglove.LocationFix`` payload; altitude is the negative depth (m, against the surface)."""
    lat, lon = ned_to_geodetic(origin, north_m, east_m)
    return {
        "timestamp": timestamp, "frame_id": frame_id, "latitude": lat, "longitude": lon,
        "altitude": -float(down_m), "position_covariance": [0.0] * 9, "position_covariance_type": 0,
    }
