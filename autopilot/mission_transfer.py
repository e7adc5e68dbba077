"""The MAVLink mission protocol: upload, download and clear of MISSION_ITEM_INT items.

Upload:   GCS MISSION_COUNT -> we MISSION_REQUEST_INT 0..n-1 <- MISSION_ITEM_INT -> we MISSION_ACK
Download: GCS MISSION_REQUEST_LIST -> we MISSION_COUNT -> GCS MISSION_REQUEST_INT k -> we MISSION_ITEM_INT
Clear:    GCS MISSION_CLEAR_ALL -> we MISSION_ACK
An empty mission answers MISSION_COUNT 0.  Only plain missions (mission_type 0) are stored; fences and
rally points are refused with MAV_MISSION_UNSUPPORTED.  A stalled upload re-requests its item on wall
time (the GCS is a real-time peer) and gives up after a few tries.  The deprecated float variants
(MISSION_ITEM, MISSION_REQUEST) are understood too: a MISSION_REQUEST is answered with MISSION_ITEM.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

from autopilot.mission import MissionItem
from quadpath_interfaces.mavlink import mavlink

log = logging.getLogger(__name__)
M = mavlink

RETRY_S = 0.3  # wall s before an upload item is asked for again
MAX_RETRIES = 5
MAX_ITEMS = 1000  # more is refused with MAV_MISSION_NO_SPACE


@dataclass
class Upload:
    """One upload in progress: who sends it, over which link, and what has arrived."""

    link: object
    sender: tuple[int, int]
    count: int
    items: list[MissionItem] = field(default_factory=list)
    requested_wall: float = 0.0
    tries: int = 0


class MissionTransfer:
    def __init__(self, fc):
        self.fc = fc
        self._upload: Upload | None = None

    def _for_us(self, msg) -> bool:
        fc = self.fc
        return (getattr(msg, "target_system", fc.system_id) in (0, fc.system_id)
                and getattr(msg, "target_component", fc.component_id) in (0, fc.component_id))

    def handle(self, link, msg) -> None:
        kind = msg.get_type()
        if not self._for_us(msg):
            return
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        mission_type = getattr(msg, "mission_type", 0)
        if kind in ("MISSION_COUNT", "MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL") and mission_type != 0:
            self._ack(link, sender, M.MAV_MISSION_UNSUPPORTED, mission_type)
            return
        if kind == "MISSION_COUNT":
            self._start_upload(link, sender, msg.count)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._receive_item(link, sender, msg)
        elif kind == "MISSION_REQUEST_LIST":
            link.endpoint.send(M.MAVLink_mission_count_message(*sender, len(self.fc.mission.items), 0))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self.fc.mission.items
            if 0 <= msg.seq < len(items):
                item = items[msg.seq]
                link.endpoint.send(item.to_message(*sender) if kind == "MISSION_REQUEST_INT"
                                   else item.to_float_message(*sender))
            else:
                self._ack(link, sender, M.MAV_MISSION_INVALID_SEQUENCE)
        elif kind == "MISSION_CLEAR_ALL":
            self.fc.mission.replace([])
            self._ack(link, sender, M.MAV_MISSION_ACCEPTED)
            self.fc.notify(M.MAV_SEVERITY_INFO, "Mission cleared")
        elif kind == "MISSION_SET_CURRENT":
            if 0 <= msg.seq < len(self.fc.mission.items):
                self.fc.mission.current_seq = msg.seq
                link.endpoint.send(self.fc.telemetry.mission_current())
        # MISSION_ACK from a GCS ends its download: nothing to do

    # --- upload ---------------------------------------------------------------------------------
    def _start_upload(self, link, sender, count: int) -> None:
        if count == 0:
            self._upload = None
            self.fc.mission.replace([])
            self._ack(link, sender, M.MAV_MISSION_ACCEPTED)
            return
        if count > MAX_ITEMS:
            self._ack(link, sender, M.MAV_MISSION_NO_SPACE)
            return
        self._upload = Upload(link, sender, count)
        self._request_next()

    def _request_next(self) -> None:
        up = self._upload
        up.link.endpoint.send(M.MAVLink_mission_request_int_message(*up.sender, len(up.items), 0))
        up.requested_wall = time.perf_counter()

    def _receive_item(self, link, sender, msg) -> None:
        up = self._upload
        if up is None or link is not up.link or sender != up.sender:
            return
        if msg.seq != len(up.items):
            self._request_next()  # out of order: ask again for the one we need
            return
        item = MissionItem.from_message(msg)
        problem = item.check()
        if problem is not None:
            self.fc.notify(M.MAV_SEVERITY_WARNING, f"Mission refused: {problem}")
            self._ack(link, sender, M.MAV_MISSION_UNSUPPORTED if "unsupported" in problem else M.MAV_MISSION_ERROR)
            self._upload = None
            return
        up.items.append(item)
        up.tries = 0
        if len(up.items) < up.count:
            self._request_next()
            return
        self.fc.mission.replace(up.items)
        self._upload = None
        self._ack(link, sender, M.MAV_MISSION_ACCEPTED)
        self.fc.notify(M.MAV_SEVERITY_INFO, f"Mission accepted: {len(self.fc.mission.items)} items")

    def poll(self) -> None:
        """Re-request a stalled upload item; give up after MAX_RETRIES."""
        up = self._upload
        if up is None or time.perf_counter() - up.requested_wall < RETRY_S:
            return
        up.tries += 1
        if up.tries > MAX_RETRIES:
            log.warning("mission upload timed out")
            self._ack(up.link, up.sender, M.MAV_MISSION_OPERATION_CANCELLED)
            self._upload = None
            return
        self._request_next()

    def _ack(self, link, sender, result: int, mission_type: int = 0) -> None:
        link.endpoint.send(M.MAVLink_mission_ack_message(*sender, result, mission_type))
