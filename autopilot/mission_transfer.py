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
from collections.abc import Callable
from dataclasses import dataclass, field

from autopilot.links import Ids, Link
from autopilot.mission import MissionItem, MissionRunner
from quadpath_interfaces.mavlink import mavlink

log = logging.getLogger(__name__)
M = mavlink

RETRY_S = 0.3  # wall s before an upload item is asked for again
MAX_RETRIES = 5
MAX_ITEMS = 1000  # more is refused with MAV_MISSION_NO_SPACE


@dataclass
class Upload:
    """One upload in progress: who sends it, over which link, and what has arrived."""

    link: Link
    sender: tuple[int, int]
    count: int
    items: list[MissionItem] = field(default_factory=list)
    requested_wall: float = 0.0
    tries: int = 0


class MissionTransfer:
    """The protocol's side of the mission: ``store`` holds the items (and the current one),
    ``notify`` tells the pilot, ``mission_current`` builds MISSION_CURRENT as it is now."""

    def __init__(self, store: MissionRunner, notify: Callable[[int, str], None], ids: Ids,
                 mission_current: Callable[[], object]):
        self.store = store
        self.notify = notify
        self.ids = ids
        self.mission_current = mission_current
        self._upload: Upload | None = None

    def _for_us(self, msg) -> bool:
        ids = self.ids
        return ids.named_in(getattr(msg, "target_system", ids.system), getattr(msg, "target_component", ids.component))

    def handle(self, link: Link, msg) -> None:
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
            link.endpoint.send(M.MAVLink_mission_count_message(*sender, len(self.store.items), 0))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            items = self.store.items
            if 0 <= msg.seq < len(items):
                item = items[msg.seq]
                link.endpoint.send(item.to_message(*sender) if kind == "MISSION_REQUEST_INT"
                                   else item.to_float_message(*sender))
            else:
                self._ack(link, sender, M.MAV_MISSION_INVALID_SEQUENCE)
        elif kind == "MISSION_CLEAR_ALL":
            self.store.replace([])
            self._ack(link, sender, M.MAV_MISSION_ACCEPTED)
            self.notify(M.MAV_SEVERITY_INFO, "Mission cleared")
        elif kind == "MISSION_SET_CURRENT" and 0 <= msg.seq < len(self.store.items):
            self.store.current_seq = msg.seq
            link.endpoint.send(self.mission_current())
        # MISSION_ACK from a GCS ends its download: nothing to do

    # --- upload ---------------------------------------------------------------------------------
    def _start_upload(self, link, sender, count: int) -> None:
        if count == 0:
            self._upload = None
            self.store.replace([])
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
            self.notify(M.MAV_SEVERITY_WARNING, f"Mission refused: {problem}")
            self._ack(link, sender, M.MAV_MISSION_UNSUPPORTED if "unsupported" in problem else M.MAV_MISSION_ERROR)
            self._upload = None
            return
        up.items.append(item)
        up.tries = 0
        if len(up.items) < up.count:
            self._request_next()
            return
        self.store.replace(up.items)
        self._upload = None
        self._ack(link, sender, M.MAV_MISSION_ACCEPTED)
        self.notify(M.MAV_SEVERITY_INFO, f"Mission accepted: {len(self.store.items)} items")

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
