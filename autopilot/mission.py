"""The mission: items as uploaded (MISSION_ITEM_INT), and flying them in AUTO.MISSION.

Supported items: NAV_WAYPOINT, NAV_TAKEOFF, NAV_LAND, NAV_RETURN_TO_LAUNCH, in frames GLOBAL_INT,
GLOBAL_RELATIVE_ALT_INT (and their non-INT twins) and LOCAL_NED, read as quadpath_interfaces.mission_items
reads them (lat/lon 0/0 leaves the position free).  A waypoint is reached inside its acceptance
radius (param2, else NAV_ACC_RAD), then held for param1 seconds.  The vehicle faces the next
waypoint while it flies there, as PX4's default MIS_YAWMODE does.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

from autopilot.cascade import CascadeTarget, Horizontal
from quadpath_interfaces.frames import flip_xy, flip_yaw, flip_z
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import mavlink
from quadpath_interfaces.mission_items import GLOBAL_FRAMES, item_position, xy_from_int, xy_to_int

M = mavlink
NAV_COMMANDS = (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
MISSION_FRAMES = GLOBAL_FRAMES + (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_MISSION)
FACE_DISTANCE = 1.0  # m: closer than this, keep the heading instead of turning toward the target
MAX_ABS_ALTITUDE_M = 10_000.0  # beyond this an item's altitude is garbage (DESIGN §9), AMSL or relative
MAX_WAYPOINT_PARAM = 3600.0  # s of hold, m of acceptance radius: more is garbage too


@dataclass(frozen=True)
class MissionItem:
    """One item as it travels (MISSION_ITEM_INT fields), kept so a download returns the upload."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    @classmethod
    def from_message(cls, msg) -> MissionItem:
        x, y = msg.x, msg.y
        if msg.get_type() == "MISSION_ITEM":  # float lat/lon or m (deprecated message): as the INT one
            x, y = xy_to_int(msg.frame, msg.x, msg.y)
        return cls(msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.param1, msg.param2,
                   msg.param3, msg.param4, int(x), int(y), float(msg.z), getattr(msg, "mission_type", 0))

    def to_message(self, target_system: int, target_component: int):
        return M.MAVLink_mission_item_int_message(target_system, target_component, self.seq, self.frame,
                                                  self.command, self.current, self.autocontinue, self.param1,
                                                  self.param2, self.param3, self.param4, self.x, self.y, self.z,
                                                  self.mission_type)

    def to_float_message(self, target_system: int, target_component: int):
        """The same item as MISSION_ITEM (float x/y), for a ground station that asked with MISSION_REQUEST."""
        x, y = xy_from_int(self.frame, self.x, self.y)
        return M.MAVLink_mission_item_message(target_system, target_component, self.seq, self.frame, self.command,
                                              self.current, self.autocontinue, self.param1, self.param2,
                                              self.param3, self.param4, x, y, self.z, self.mission_type)

    def check(self) -> str | None:
        """Why the autopilot cannot fly this item, or None."""
        if self.command not in NAV_COMMANDS:
            return f"item {self.seq}: command {self.command} unsupported"
        if self.frame not in MISSION_FRAMES or (self.frame == M.MAV_FRAME_MISSION
                                                and self.command != M.MAV_CMD_NAV_RETURN_TO_LAUNCH):
            return f"item {self.seq}: frame {self.frame} unsupported"
        if self.command != M.MAV_CMD_NAV_RETURN_TO_LAUNCH and self.frame != M.MAV_FRAME_MISSION:
            if not math.isfinite(self.z) or abs(self.z) > MAX_ABS_ALTITUDE_M:
                return f"item {self.seq}: altitude {self.z} out of range"
            if self.frame != M.MAV_FRAME_LOCAL_NED and not (abs(self.x) <= 90e7 and abs(self.y) <= 180e7):
                return f"item {self.seq}: latitude/longitude out of range"
        if self.command == M.MAV_CMD_NAV_WAYPOINT:
            for name, value in (("hold time", self.param1), ("acceptance radius", self.param2)):
                if not math.isnan(value) and not 0.0 <= value <= MAX_WAYPOINT_PARAM:  # NaN: default
                    return f"item {self.seq}: {name} {value} out of range"
        return None

    def local_target(self, home: Home) -> tuple[float | None, float | None, float | None]:
        """(x, y, z) in the paper's world frame; None where the item leaves a coordinate free."""
        north, east, down = item_position(self, home)
        x, y = (None, None) if north is None else flip_xy(north, east)
        return x, y, (None if down is None else flip_z(down))


class HandOver(str, Enum):
    """What the mission hands the vehicle over to, instead of a cascade target."""

    LAND = "land"  # AUTO.LAND, over the land item's position
    RTL = "rtl"  # AUTO.RTL
    DONE = "done"  # the last item is done: AUTO.LOITER


class MissionView(NamedTuple):
    """The mission as MISSION_CURRENT reports it."""

    count: int
    current_seq: int
    finished: bool


class MissionRunner:
    """Flies the stored items; ``update`` returns a cascade target or a HandOver.

    NAV_TAKEOFF climbs where the vehicle stands, on a ramp at MPC_TKO_SPEED (as AUTO.TAKEOFF);
    NAV_WAYPOINT flies to the point (the cascade limits the speed to MPC_XY_VEL_MAX); NAV_LAND first
    flies to the item's position at the current altitude, then hands over to AUTO.LAND;
    NAV_RETURN_TO_LAUNCH hands over to AUTO.RTL.  Each item is reported with MISSION_ITEM_REACHED."""

    def __init__(self, params, home: Home, reached: Callable[[int], None]):
        self.params = params
        self.home = home
        self.items: list[MissionItem] = []
        self.current_seq = 0
        self.reached = reached  # MISSION_ITEM_REACHED
        self._target: list[float] = [0.0, 0.0, 0.0, 0.0]
        self._ramp_z = 0.0
        self._hold_until: float | None = None

    @property
    def has_items(self) -> bool:
        return bool(self.items)

    @property
    def finished(self) -> bool:
        return bool(self.items) and self.current_seq >= len(self.items)

    @property
    def target_xy(self) -> tuple[float, float]:
        """Where the current (or just completed) item steers, paper world frame."""
        return self._target[0], self._target[1]

    def view(self) -> MissionView:
        return MissionView(len(self.items), self.current_seq, self.finished)

    def replace(self, items: list[MissionItem]) -> None:
        self.items = list(items)
        self.current_seq = 0

    def start(self, t: float, s) -> None:
        if self.current_seq >= len(self.items):  # a finished mission starts over
            self.current_seq = 0
        self._target = [s.x, s.y, s.z, s.psi]
        self._hold_until = None
        self._load(s)

    def wants_climb(self, s) -> bool:
        return self.has_items and self._target[2] > s.z + 0.05

    def _load(self, s) -> None:
        if self.current_seq >= len(self.items):
            return
        item = self.items[self.current_seq]
        x, y, z = item.local_target(self.home)
        tgt = self._target
        if item.command == M.MAV_CMD_NAV_TAKEOFF:
            x, y = s.x, s.y  # PX4 climbs where it stands
            self._ramp_z = s.z
        elif item.command == M.MAV_CMD_NAV_LAND:
            z = None  # approach at the current altitude; AUTO.LAND finds the ground
        tgt[0] = tgt[0] if x is None else x
        tgt[1] = tgt[1] if y is None else y
        tgt[2] = tgt[2] if z is None else z
        if math.isfinite(item.param4) and item.command == M.MAV_CMD_NAV_WAYPOINT:
            tgt[3] = flip_yaw(math.radians(item.param4))
        elif math.hypot(tgt[0] - s.x, tgt[1] - s.y) > FACE_DISTANCE:
            tgt[3] = math.atan2(tgt[1] - s.y, tgt[0] - s.x)

    def _advance(self, s, load_next: bool = True) -> None:
        """Report the current item reached and move on (a hand-over to LAND / RTL loads nothing:
        the target stays where that item steered, and ``start`` loads the next one on a restart)."""
        self.reached(self.current_seq)
        self.current_seq += 1
        self._hold_until = None
        if load_next:
            self._load(s)

    def update(self, t: float, s, dt: float) -> CascadeTarget | HandOver:
        if self.current_seq >= len(self.items):
            return HandOver.DONE
        item = self.items[self.current_seq]
        x, y, z, yaw = self._target
        if item.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            self._advance(s, load_next=False)
            return HandOver.RTL
        if item.command == M.MAV_CMD_NAV_LAND:
            if math.hypot(s.x - x, s.y - y) < self.params["NAV_ACC_RAD"]:
                self._advance(s, load_next=False)
                return HandOver.LAND
            return CascadeTarget(Horizontal.POSITION, x, y, z, yaw)
        waypoint = item.command == M.MAV_CMD_NAV_WAYPOINT
        radius = item.param2 if waypoint and item.param2 > 0 else self.params["NAV_ACC_RAD"]
        if math.dist((s.x, s.y, s.z), (x, y, z)) < radius and self._hold_until is None:
            self._hold_until = t + (item.param1 if waypoint and item.param1 > 0 else 0.0)
        if self._hold_until is not None and t >= self._hold_until:
            self._advance(s)  # the next item steers from the next tick on
            if self.current_seq >= len(self.items):
                return HandOver.DONE
            x, y, z, yaw = self._target
            return CascadeTarget(Horizontal.POSITION, x, y, z, yaw)
        if item.command == M.MAV_CMD_NAV_TAKEOFF:
            self._ramp_z = min(self._ramp_z + self.params["MPC_TKO_SPEED"] * dt, z)
            z = self._ramp_z
        return CascadeTarget(Horizontal.POSITION, x, y, z, yaw)
