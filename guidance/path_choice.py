"""The course the guidance flies, by command-line reference.

* a registered path or ``module:callable`` (``guidance.registry``), built from its parameters and
  extended to the laps flown (``Path.for_laps``);
* ``mission``: the mission stored in the autopilot, downloaded over MAVLink (MISSION_REQUEST_LIST ...),
  as a polyline through its NAV_WAYPOINT items.  Take-off and landing are the flight plan's, so those
  items only say where the path begins: above the NAV_TAKEOFF item's position (where the vehicle
  stands if it gives none), at the first waypoint's altitude.  A mission is flown once: one "lap" is
  the whole polyline."""

from __future__ import annotations

import logging
import math
import time

from guidance.paths import Path, Polyline
from guidance.registry import MISSION, build_path
from quadpath_interfaces.frames import flip
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import mavlink
from quadpath_interfaces.mission_items import item_position

log = logging.getLogger(__name__)
M = mavlink

REQUEST_WAIT_S = 0.3  # wall s for an answer before a download request goes again
SAME_POINT_M = 0.01


def build_course(ref: str, params: dict, laps: float, link) -> Path:
    """The course for ``laps`` laps of the path ``ref`` (the mission: downloaded over ``link``)."""
    if ref == MISSION:
        if params:
            raise ValueError(f"the mission path takes no parameters (given: {', '.join(params)})")
        if laps > 1.0:
            raise ValueError("a mission is flown once: --laps must be at most 1")
        home = _home(link, timeout_s=10.0)
        return Polyline(mission_polyline(download_mission(link), home)).for_laps(laps)
    return build_path(ref, params).for_laps(laps)


def download_mission(link, timeout_s: float = 10.0) -> list:
    """The autopilot's mission items (MISSION_ITEM_INT), in order: MISSION_REQUEST_LIST ->
    MISSION_COUNT, then MISSION_REQUEST_INT k -> MISSION_ITEM_INT k, each re-requested until it
    comes; MISSION_ACK closes the transfer."""
    target = link.target
    items: dict[int, object] = {}
    count = None
    deadline = time.perf_counter() + timeout_s
    while count is None or len(items) < count:
        if time.perf_counter() > deadline:
            raise ValueError("mission download timed out")
        if count is None:
            link.endpoint.send(M.MAVLink_mission_request_list_message(*target, M.MAV_MISSION_TYPE_MISSION))
        else:
            seq = min(set(range(count)) - set(items))
            link.endpoint.send(M.MAVLink_mission_request_int_message(*target, seq, M.MAV_MISSION_TYPE_MISSION))
        end = time.perf_counter() + REQUEST_WAIT_S
        progress = False
        while not progress and time.perf_counter() < end:
            for msg in link.poll(end - time.perf_counter(), keep=("MISSION_COUNT", "MISSION_ITEM_INT")):
                if msg.get_type() == "MISSION_COUNT":
                    progress = progress or count is None
                    count = msg.count
                elif count is not None and 0 <= msg.seq < count and msg.seq not in items:
                    items[msg.seq] = msg
                    progress = True
    if count:
        link.endpoint.send(M.MAVLink_mission_ack_message(*target, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_MISSION))
    log.info("mission downloaded: %d items", count)
    return [items[seq] for seq in range(count)]


def mission_polyline(items: list, home: Home) -> list[tuple[float, float, float]]:
    """The path through the mission's waypoints, paper world frame, starting above its take-off point."""
    points = []
    takeoff_ne = (0.0, 0.0)  # home, where quadpath spawns a mission's vehicle
    for msg in items:
        if msg.command == M.MAV_CMD_NAV_TAKEOFF and not points:
            n, e, _ = item_position(msg, home)
            if n is not None:
                takeoff_ne = (n, e)
        elif msg.command == M.MAV_CMD_NAV_WAYPOINT:
            n, e, d = item_position(msg, home)
            if n is None or d is None:
                raise ValueError(f"mission item {msg.seq}: a waypoint needs a position and an altitude")
            points.append(flip(n, e, d))
    if len(points) < 2:
        raise ValueError(f"the mission has {len(points)} waypoints; a path needs at least two")
    start = flip(takeoff_ne[0], takeoff_ne[1], 0.0)[:2] + (points[0][2],)
    if math.dist(start, points[0]) > SAME_POINT_M:
        points.insert(0, start)
    log.info("mission path: %d waypoints from (%.2f, %.2f, %.2f)", len(points), *points[0])
    return points


def _home(link, timeout_s: float) -> Home:
    deadline = time.perf_counter() + timeout_s
    while link.status.home is None:
        if time.perf_counter() > deadline:
            raise ValueError("no HOME_POSITION from the vehicle")
        link.endpoint.send(link.command_message(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION))
        link.poll(REQUEST_WAIT_S)
    return Home(*link.status.home)
