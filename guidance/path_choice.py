"""The paths the guidance can fly, by command-line name.

* ``helix``: the survey's eq. (44), A = 3 m, for the requested laps (plus a run-out for the VTP).
* ``mission``: the mission stored in the autopilot, downloaded over MAVLink, as a polyline through its
  waypoints (take-off and landing items are left to the flight plan)."""

from __future__ import annotations

import logging
import math
import time

from paths import Helix, Polyline
from wire.frames import flip
from wire.geodesy import Home
from wire.mavlink import mavlink

log = logging.getLogger(__name__)
M = mavlink

PATHS = ("helix", "mission")
RUN_OUT_RAD = 1.0  # path beyond the last lap, so the look-ahead always has somewhere to aim


def build_path(name: str, laps: float, link):
    """(path, γ per lap)."""
    if name == "helix":
        return Helix(gamma_end=2.0 * math.pi * laps + RUN_OUT_RAD), 2.0 * math.pi
    if name == "mission":
        waypoints = download_waypoints(link)
        path = Polyline(waypoints, extension_m=2.0)
        return path, path.gamma_end - 2.0
    raise ValueError(f"unknown path {name!r} ({', '.join(PATHS)})")


def download_waypoints(link, timeout_s: float = 10.0) -> list[tuple[float, float, float]]:
    """MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_REQUEST_INT k -> MISSION_ITEM_INT, then ACK;
    waypoints into the paper's world frame through the vehicle's home."""
    home = _home(link, timeout_s)
    target = link.target
    items = {}
    count = None
    deadline = time.perf_counter() + timeout_s
    while count is None or len(items) < count:
        if time.perf_counter() > deadline:
            raise ValueError("mission download timed out")
        if count is None:
            link.endpoint.send(M.MAVLink_mission_request_list_message(*target, 0))
        else:
            seq = min(set(range(count)) - set(items))
            link.endpoint.send(M.MAVLink_mission_request_int_message(*target, seq, 0))
        end = time.perf_counter() + 0.3
        while time.perf_counter() < end:
            for msg in link.poll(end - time.perf_counter(), keep=("MISSION_COUNT", "MISSION_ITEM_INT")):
                if msg.get_type() == "MISSION_COUNT":
                    count = msg.count
                else:
                    items[msg.seq] = msg
            if count is not None and (count == 0 or len(items) >= count):
                break
    link.endpoint.send(M.MAVLink_mission_ack_message(*target, M.MAV_MISSION_ACCEPTED, 0))
    points = []
    for seq in range(count):
        msg = items[seq]
        if msg.command != M.MAV_CMD_NAV_WAYPOINT:
            continue
        if msg.frame == M.MAV_FRAME_LOCAL_NED:
            n, e, d = msg.x * 1e-4, msg.y * 1e-4, msg.z
        else:
            rel = msg.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
            n, e, d = home.to_local(msg.x * 1e-7, msg.y * 1e-7, msg.z + (home.alt_m if rel else 0.0))
        points.append(flip(n, e, d))
    if len(points) < 2:
        raise ValueError(f"the mission has {len(points)} waypoints; a path needs at least two")
    log.info("mission: %d waypoints", len(points))
    return points


def _home(link, timeout_s: float) -> Home:
    deadline = time.perf_counter() + timeout_s
    while link.status.home is None:
        if time.perf_counter() > deadline:
            raise ValueError("no HOME_POSITION from the vehicle")
        link.endpoint.send(link.command_message(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION))
        link.poll(0.3)
    return Home(*link.status.home)
