"""Home and the local NED frame: one flat-earth projection used by everyone, so HIL_GPS,
GLOBAL_POSITION_INT, HOME_POSITION and mission waypoints agree with LOCAL_POSITION_NED."""

from __future__ import annotations

import math
from typing import NamedTuple

EARTH_RADIUS_M = 6371000.0
COURSE_MIN_SPEED_MPS = 0.2  # slower than this a GPS's course over ground means nothing: "unknown"
COURSE_UNKNOWN = 65535  # UINT16_MAX, the "unknown" of HIL_GPS.cog and GPS_RAW_INT.cog


def course_over_ground_cdeg(v_north: float, v_east: float) -> int:
    """Course over ground as HIL_GPS and GPS_RAW_INT carry it: centidegrees from north, 0..35999,
    or COURSE_UNKNOWN below COURSE_MIN_SPEED_MPS."""
    if math.hypot(v_north, v_east) <= COURSE_MIN_SPEED_MPS:
        return COURSE_UNKNOWN
    return round(math.degrees(math.atan2(v_east, v_north)) * 100) % 36000


class Home(NamedTuple):
    """Geodetic origin of the local frame. Default: PX4 SITL's home (Zürich)."""

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_m: float = 488.0  # AMSL

    @classmethod
    def parse(cls, text: str) -> Home:
        """'lat,lon,alt' in degrees and metres."""
        try:
            lat, lon, alt = (float(v) for v in text.split(","))
        except ValueError:
            raise ValueError(f"home must be 'lat,lon,alt', not {text!r}") from None
        if not (-90.0 < lat < 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
            raise ValueError(f"home {text!r} is out of range")
        return cls(lat, lon, alt)

    def to_global(self, north: float, east: float, down: float) -> tuple[float, float, float]:
        """Local NED (m) -> (lat deg, lon deg, alt m AMSL)."""
        lat = self.lat_deg + math.degrees(north / EARTH_RADIUS_M)
        lon = self.lon_deg + math.degrees(east / (EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))))
        return lat, lon, self.alt_m - down

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m AMSL) -> local NED (m)."""
        north = math.radians(lat_deg - self.lat_deg) * EARTH_RADIUS_M
        east = math.radians(lon_deg - self.lon_deg) * EARTH_RADIUS_M * math.cos(math.radians(self.lat_deg))
        return north, east, self.alt_m - alt_m
