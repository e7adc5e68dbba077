"""Mission files, and putting a mission into a running autopilot as a ground station does.

A mission file lists waypoints in metres from home, north, east, down (MAVLink's local NED):

    JSON:   {"waypoints": [[0, 0, -3], [6, 0, -3], [6, 6, -4], [0, 6, -3]], "end": "land"}
    text:   one "north east down" per line; '#' starts a comment; a line "end rtl" picks the ending

``end`` is "land" (default: land at the last waypoint), "rtl" (return to launch) or "none".  The
upload is a complete PX4-style mission, so the same file also flies in AUTO.MISSION: NAV_TAKEOFF
where the vehicle stands (to the first waypoint's height), one NAV_WAYPOINT per point, then the
ending; positions travel as lat/lon from home (GLOBAL_RELATIVE_ALT_INT), as QGroundControl sends them.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import LOOPBACK, mavlink
from quadpath_interfaces.signing import LINK_ID_MISSION_UPLOAD, SigningKey, setup_pymavlink_signing

log = logging.getLogger(__name__)
M = mavlink

ENDINGS = {"land": M.MAV_CMD_NAV_LAND, "rtl": M.MAV_CMD_NAV_RETURN_TO_LAUNCH, "none": None}
GCS_IDS = (255, 190)  # source system / component of a ground station (QGroundControl's)
RESEND_S = 0.5  # wall s without an answer before the last message goes again
UPLOAD_FRAME = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
MAX_COORDINATE_M = 1e5  # a waypoint farther than this from home is a typo


@dataclass(frozen=True)
class MissionPlan:
    waypoints: tuple[tuple[float, float, float], ...]  # north, east, down (m from home)
    end: str = "land"

    def __post_init__(self):
        if len(self.waypoints) < 2:
            raise ValueError("a mission needs at least two waypoints")
        if self.end not in ENDINGS:
            raise ValueError(f"mission end must be one of {', '.join(ENDINGS)}, not {self.end!r}")
        for w in self.waypoints:
            if not (isinstance(w, tuple) and len(w) == 3
                    and all(isinstance(v, (int, float)) and abs(v) < MAX_COORDINATE_M for v in w)):
                raise ValueError(f"a waypoint is north, east, down in metres, not {w!r}")
            if w[2] >= 0.0:
                raise ValueError(f"waypoint {w!r} is not above home (down must be negative)")

    def items(self, home: Home, target: tuple[int, int] = (1, 1)) -> list:
        """The MISSION_ITEM_INT messages of this mission, seq 0..n-1."""
        def item(seq, command, north=None, east=None, down=0.0, p1=0.0, p2=0.0, p4=float("nan")):
            if north is None:
                x = y = 0  # lat/lon 0/0: where the vehicle is
            else:
                lat, lon, _ = home.to_global(north, east, down)
                x, y = round(lat * 1e7), round(lon * 1e7)
            return M.MAVLink_mission_item_int_message(*target, seq, UPLOAD_FRAME, command, int(seq == 0), 1,
                                                      p1, p2, 0.0, p4, x, y, -down, M.MAV_MISSION_TYPE_MISSION)

        out = [item(0, M.MAV_CMD_NAV_TAKEOFF, down=self.waypoints[0][2])]
        for n, e, d in self.waypoints:
            out.append(item(len(out), M.MAV_CMD_NAV_WAYPOINT, n, e, d))
        ending = ENDINGS[self.end]
        if ending == M.MAV_CMD_NAV_LAND:
            n, e, _ = self.waypoints[-1]
            out.append(item(len(out), ending, n, e, 0.0))
        elif ending is not None:
            out.append(item(len(out), ending))
        return out


def load_mission(path: Path | str) -> MissionPlan:
    """Read a JSON or plain-text mission file; ValueError with one clear line if it is not one."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"cannot read the mission file {path}: {exc.strerror}") from None
    if text.lstrip().startswith("{"):
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
        waypoints = doc.get("waypoints") if isinstance(doc, dict) else None
        if not isinstance(waypoints, list):
            raise ValueError(f"{path}: expected {{\"waypoints\": [[north, east, down], ...]}}")
        return MissionPlan(tuple(tuple(w) if isinstance(w, list) else w for w in waypoints),
                           str(doc.get("end", "land")))
    waypoints, end = [], "land"
    for number, line in enumerate(text.splitlines(), 1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        if words[0] == "end" and len(words) == 2:
            end = words[1]
            continue
        try:
            north, east, down = (float(w) for w in words)
        except ValueError:
            raise ValueError(f"{path}:{number}: expected 'north east down' in metres") from None
        waypoints.append((north, east, down))
    return MissionPlan(tuple(waypoints), end)


def upload_mission(items: list, gcs_port: int, timeout_s: float = 20.0, signing_key: SigningKey | None = None) -> None:
    """Upload ``items`` over the autopilot's GCS link as a ground station listening on
    127.0.0.1:``gcs_port`` (the link's remote port) does; raises RuntimeError if it is refused.
    ``signing_key``: the stack's, for a signed stack."""
    from pymavlink import mavutil

    conn = mavutil.mavlink_connection(f"udpin:{LOOPBACK}:{gcs_port}", source_system=GCS_IDS[0],
                                      source_component=GCS_IDS[1])
    if signing_key is not None:
        setup_pymavlink_signing(conn, signing_key, LINK_ID_MISSION_UPLOAD)
    try:
        deadline = time.monotonic() + timeout_s
        if conn.wait_heartbeat(timeout=timeout_s) is None:
            raise RuntimeError(f"no autopilot heartbeat on udp {LOOPBACK}:{gcs_port}")
        target = (conn.target_system, M.MAV_COMP_ID_AUTOPILOT1)
        last = conn.mav.mission_count_encode(*target, len(items), M.MAV_MISSION_TYPE_MISSION)
        sent = -float("inf")
        while time.monotonic() < deadline:
            if time.monotonic() - sent >= RESEND_S:
                conn.mav.send(last)
                sent = time.monotonic()
            msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True,
                                  timeout=0.1)
            if msg is None:
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type != M.MAV_MISSION_ACCEPTED:
                    raise RuntimeError(f"the autopilot refused the mission (MAV_MISSION_RESULT {msg.type})")
                log.info("mission uploaded: %d items", len(items))
                return
            if 0 <= msg.seq < len(items):
                last = items[msg.seq]
                conn.mav.send(last)
                sent = time.monotonic()
        raise RuntimeError("mission upload timed out")
    finally:
        conn.close()
