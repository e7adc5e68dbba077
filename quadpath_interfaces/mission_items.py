"""Where a mission item or a positional command points: MAVLink's frames, decoded once.

* Local frames (LOCAL_NED, LOCAL_OFFSET_NED): x, y, z in m, NED from home.  MISSION_ITEM_INT and
  COMMAND_INT carry x, y as m × 1e4.
* Global frames: x, y are latitude and longitude, carried as degE7 by the INT messages; z is an
  altitude above mean sea level, or above home in the RELATIVE_ALT frames.  A COMMAND_LONG has no
  frame (None here): its position is global, its altitude AMSL.
* A mission item whose lat/lon are both 0 leaves its position free (where the vehicle is), and a
  non-finite altitude leaves the altitude free.

Used by the autopilot (mission items, DO_REPOSITION, NAV_TAKEOFF) and by the guidance (the path
through a downloaded mission), so both read an item the same way.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from quadpath_interfaces.frames import flip_z
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import mavlink as M

LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED)
GLOBAL_AMSL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
GLOBAL_RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
GLOBAL_FRAMES = GLOBAL_AMSL_FRAMES + GLOBAL_RELATIVE_FRAMES

LOCAL_INT_PER_M = 1e4  # MISSION_ITEM_INT / COMMAND_INT x, y in a local frame
GLOBAL_INT_PER_DEG = 1e7  # ... and in a global one (degE7)
LOCAL_M_PER_INT = 1e-4
GLOBAL_DEG_PER_INT = 1e-7


class ItemPosition(NamedTuple):
    """NED from home, m; None where the item leaves a coordinate free."""

    north: float | None
    east: float | None
    down: float | None


def is_local(frame: int | None) -> bool:
    return frame in LOCAL_FRAMES


def xy_from_int(frame: int | None, x: float, y: float) -> tuple[float, float]:
    """An INT message's x, y -> m (local frames) or degrees (global frames)."""
    scale = LOCAL_M_PER_INT if is_local(frame) else GLOBAL_DEG_PER_INT
    return x * scale, y * scale


def xy_to_int(frame: int | None, x: float, y: float) -> tuple[int, int]:
    """m or degrees -> an INT message's x, y (MISSION_ITEM's floats as MISSION_ITEM_INT carries them)."""
    scale = LOCAL_INT_PER_M if is_local(frame) else GLOBAL_INT_PER_DEG
    return round(x * scale), round(y * scale)


def north_east(frame: int | None, x: float, y: float, home: Home) -> tuple[float, float]:
    """A decoded horizontal position (m in a local frame, lat/lon in degrees otherwise) -> north, east (m)."""
    if is_local(frame):
        return x, y
    north, east, _ = home.to_local(x, y, home.alt_m)
    return north, east


def height_above_home(frame: int | None, z: float, home: Home) -> float:
    """An altitude as height above home (m, up): z is down in a local frame, above home in a
    RELATIVE_ALT frame, above mean sea level otherwise."""
    if is_local(frame):
        return flip_z(z)
    if frame in GLOBAL_RELATIVE_FRAMES:
        return z
    return z - home.alt_m


def item_position(item, home: Home) -> ItemPosition:
    """Where a mission item (anything with MISSION_ITEM_INT's frame, x, y, z) points, NED."""
    frame = item.frame
    free_xy = not is_local(frame) and item.x == 0 and item.y == 0
    north, east = north_east(frame, *xy_from_int(frame, item.x, item.y), home)
    down = flip_z(height_above_home(frame, item.z, home)) if math.isfinite(item.z) else None
    return ItemPosition(None if free_xy else north, None if free_xy else east, down)
