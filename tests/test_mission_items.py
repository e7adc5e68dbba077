"""How a mission item or a positional command is read (quadpath_interfaces.mission_items): frames,
INT scaling, relative against AMSL altitude, lat/lon 0/0 as "free"."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.mission_items import height_above_home, item_position, north_east, xy_from_int, xy_to_int

HOME = Home()


def item(frame: int, x: int, y: int, z: float) -> SimpleNamespace:
    return SimpleNamespace(frame=frame, x=x, y=y, z=z)


def test_local_items_carry_metres_times_1e4_and_z_down():
    assert item_position(item(M.MAV_FRAME_LOCAL_NED, 30_000, -20_000, -2.5), HOME) == pytest.approx((3.0, -2.0, -2.5))
    assert xy_to_int(M.MAV_FRAME_LOCAL_NED, 3.0, -2.0) == (30_000, -20_000)
    assert xy_from_int(M.MAV_FRAME_LOCAL_OFFSET_NED, 10_000, 0) == (1.0, 0.0)


def test_global_items_carry_deg_e7_and_an_altitude_amsl_or_above_home():
    lat, lon = HOME.to_global(10.0, -5.0, 0.0)[:2]
    x, y = xy_to_int(M.MAV_FRAME_GLOBAL_INT, lat, lon)
    relative = item_position(item(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, x, y, 3.0), HOME)
    amsl = item_position(item(M.MAV_FRAME_GLOBAL_INT, x, y, HOME.alt_m + 3.0), HOME)
    assert relative == pytest.approx((10.0, -5.0, -3.0), abs=0.01)  # degE7: ~1 cm
    assert amsl == pytest.approx(relative)
    assert height_above_home(None, HOME.alt_m + 3.0, HOME) == pytest.approx(3.0)  # COMMAND_LONG: AMSL
    assert height_above_home(M.MAV_FRAME_LOCAL_NED, -3.0, HOME) == 3.0


def test_lat_lon_zero_leaves_the_position_free_and_a_nan_altitude_the_altitude():
    free = item_position(item(M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 0, 0, 4.0), HOME)
    assert free.north is None and free.east is None and free.down == -4.0
    assert item_position(item(M.MAV_FRAME_GLOBAL_INT, 1, 1, math.nan), HOME).down is None
    assert item_position(item(M.MAV_FRAME_LOCAL_NED, 0, 0, -1.0), HOME) == (0.0, 0.0, -1.0)  # local 0/0 is home


def test_a_command_position_in_degrees_or_metres():
    assert north_east(M.MAV_FRAME_LOCAL_NED, 2.0, 3.0, HOME) == (2.0, 3.0)
    lat, lon = HOME.to_global(7.0, 8.0, 0.0)[:2]
    assert north_east(M.MAV_FRAME_GLOBAL, lat, lon, HOME) == pytest.approx((7.0, 8.0), abs=1e-6)
