"""COMMAND_LONG and COMMAND_INT (compat facts §7): one handler per command, each answered with
COMMAND_ACK and the right MAV_RESULT; commands quadpath does not implement get UNSUPPORTED.

As PX4: a command runs only if it names this system and this component (or component 0); a command
for anyone else is not answered at all (REQUEST_AUTOPILOT_CAPABILITIES and REQUEST_PROTOCOL_VERSION
are also taken from system 0).  NaN parameters mean "default"; an infinite parameter, a COMMAND_LONG
carrying COMMAND_INT's INT32_MAX "unset" marker, or a position or altitude nobody could mean is
DENIED (DESIGN §9), with a STATUSTEXT where a pilot should know why.

Out-of-range but finite arguments are read as PX4 reads them (README, *PX4 command semantics*):
integer arguments are rounded (a message id, ARM_DISARM's action and force magic), a take-off
altitude below the minimum is raised to it ("Using minimum takeoff altitude"), any negative message
interval stops the stream; PX4's refusals are kept (an ARM_DISARM action other than 0 or 1, a
MISSION_START item beyond the mission, a message nobody can send, HEARTBEAT's interval).

REQUEST_PROTOCOL_VERSION answers UNSUPPORTED (and REQUEST_MESSAGE for message 300 DENIED, as for any
message we cannot send): pymavlink's common dialect has no PROTOCOL_VERSION message to send, and
quadpath speaks MAVLink 2 only anyway (the MAVLINK2 capability bit of AUTOPILOT_VERSION says so).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import NamedTuple

from autopilot.commander import Commander
from autopilot.estimator import Estimate
from autopilot.links import Ids, Link
from autopilot.lockstep import CLIENT_FINISHED, CLIENT_LEFT
from autopilot.mission import MissionRunner
from autopilot.telemetry import OnDemand
from quadpath_interfaces.frames import flip_xy, flip_yaw
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import CMD_LOCKSTEP_CLIENT, FORCE_ARM_MAGIC, mavlink
from quadpath_interfaces.mission_items import (
    GLOBAL_FRAMES,
    GLOBAL_RELATIVE_FRAMES,
    height_above_home,
    is_local,
    north_east,
    xy_from_int,
)
from quadpath_interfaces.px4 import FlightMode, mode_from_parts

log = logging.getLogger(__name__)
M = mavlink

ACCEPTED, DENIED, UNSUPPORTED, FAILED = (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED,
                                          M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_FAILED)
TEMPORARILY_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
INT32_MAX = 2**31 - 1
INT32_MAX_IN_FLOAT = float(2**31)  # INT32_MAX as a float32 param rounds to 2^31 (as C's comparison does)
PROGRESS_UNKNOWN = 255  # COMMAND_ACK.progress when the result is final

#: Beyond these a target is garbage or a typo, not a place to fly to (DESIGN §9: absurd values).
MAX_HEIGHT_M = 1000.0  # above home
MAX_RANGE_M = 50_000.0  # horizontal distance from home

#: Commands PX4 also takes when addressed to system 0 (MR).
BROADCAST_OK = (M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, M.MAV_CMD_REQUEST_PROTOCOL_VERSION)

REPOSITION_FRAMES = GLOBAL_FRAMES + (M.MAV_FRAME_LOCAL_NED,)


class Command(NamedTuple):
    """A command with its parameters normalised: p5/p6 as float degrees (or metres), NaN = unset."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None  # COMMAND_INT only
    link: Link  # where it came in, and where its answers go
    sender: tuple[int, int]  # system, component
    address: tuple[str, int]  # the sender's UDP address

    def p(self, i: int) -> float:
        return self.params[i - 1]

    def given(self, i: int) -> bool:
        return math.isfinite(self.params[i - 1])

    def integer(self, i: int) -> int:
        """An integer argument as PX4 reads it: rounded to the nearest (lroundf), not truncated."""
        return round(self.params[i - 1])


class Answer(NamedTuple):
    """A handler's answer: the COMMAND_ACK result, and messages sent after the ACK on the command's
    link (a requested message follows its ACK, as PX4 sends it)."""

    result: int
    follow_ups: tuple = ()


class Instant(NamedTuple):
    """The autopilot's clock and estimate when a command is handled."""

    time_us: int
    estimate: Estimate | None

    @property
    def t(self) -> float:
        return self.time_us * 1e-6


class LockstepControl(NamedTuple):
    """Registration of the lockstep offboard client (the flight controller holds the client)."""

    register: Callable[[Link, tuple[str, int], int], int]  # (link, address, sample interval µs) -> MAV_RESULT
    unregister: Callable[[str], None]  # (reason)


def from_message(msg, link: Link, address: tuple[str, int]) -> Command:
    sender = (msg.get_srcSystem(), msg.get_srcComponent())
    if msg.get_type() == "COMMAND_INT":
        x = float("nan") if msg.x == INT32_MAX else msg.x
        y = float("nan") if msg.y == INT32_MAX else msg.y
        params = (msg.param1, msg.param2, msg.param3, msg.param4, *xy_from_int(msg.frame, x, y), msg.z)
        return Command(msg.command, params, msg.frame, link, sender, address)
    params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    return Command(msg.command, params, None, link, sender, address)


class CommandHandler:
    """Answers each command for this vehicle with one COMMAND_ACK, then the handler's follow-ups."""

    def __init__(self, ids: Ids, commander: Commander, mission: MissionRunner, home: Home,
                 now: Callable[[], Instant], notify: Callable[[int, str], None], messages: OnDemand,
                 lockstep: LockstepControl):
        self.ids = ids
        self.commander = commander
        self.mission = mission
        self.home = home
        self.now = now
        self.notify = notify
        self.messages = messages
        self.lockstep = lockstep
        self.handlers: dict[int, Callable[[Command], Answer]] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self.arm_disarm,
            M.MAV_CMD_NAV_TAKEOFF: self.takeoff,
            M.MAV_CMD_NAV_LAND: self.land,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH: self.return_to_launch,
            M.MAV_CMD_DO_SET_MODE: self.set_mode,
            M.MAV_CMD_DO_REPOSITION: self.reposition,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self.set_message_interval,
            M.MAV_CMD_GET_MESSAGE_INTERVAL: self.get_message_interval,
            M.MAV_CMD_REQUEST_MESSAGE: self.request_message,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self.request_autopilot_capabilities,
            M.MAV_CMD_GET_HOME_POSITION: lambda c: self._emit(M.MAVLINK_MSG_ID_HOME_POSITION),
            M.MAV_CMD_MISSION_START: self.mission_start,
            CMD_LOCKSTEP_CLIENT: self.lockstep_client,
        }
        self.unsupported = 0  # counters (DESIGN §9)
        self.refused = 0
        self.ignored = 0  # addressed to someone else

    def for_us(self, msg) -> bool:
        ids = self.ids
        system_ok = msg.target_system == ids.system or (msg.target_system == 0 and msg.command in BROADCAST_OK)
        return system_ok and msg.target_component in (0, ids.component)

    def handle(self, msg, link: Link, address: tuple[str, int]) -> None:
        """COMMAND_LONG or COMMAND_INT from ``address`` on ``link``."""
        if not self.for_us(msg):
            self.ignored += 1
            return  # not for us: PX4 does not answer either
        cmd = from_message(msg, link, address)
        unset_marker = msg.get_type() == "COMMAND_LONG" and msg.param5 == msg.param6 == INT32_MAX_IN_FLOAT
        if unset_marker:
            self._send(cmd, Answer(DENIED))  # PX4: COMMAND_LONG carrying COMMAND_INT's "unset" marker
        else:
            self._send(cmd, self._answer(cmd))

    def handle_set_mode(self, msg, link: Link, address: tuple[str, int]) -> None:
        """SET_MODE, as PX4 takes it: a DO_SET_MODE (base mode, main mode, sub mode) in another
        envelope, answered with that command's COMMAND_ACK."""
        if msg.target_system != self.ids.system:
            self.ignored += 1
            return
        main, sub = (msg.custom_mode >> 16) & 0xFF, (msg.custom_mode >> 24) & 0xFF
        nan = math.nan
        cmd = Command(M.MAV_CMD_DO_SET_MODE, (float(msg.base_mode), float(main), float(sub), nan, nan, nan, nan),
                      None, link, (msg.get_srcSystem(), msg.get_srcComponent()), address)
        self._send(cmd, self._answer(cmd))

    def _send(self, cmd: Command, answer: Answer) -> None:
        """The ACK first, then the follow-ups, all on the command's link."""
        if answer.result not in (ACCEPTED, M.MAV_RESULT_IN_PROGRESS):
            self.refused += 1
        endpoint = cmd.link.endpoint
        endpoint.send(M.MAVLink_command_ack_message(cmd.command, answer.result, PROGRESS_UNKNOWN, 0, *cmd.sender))
        for msg in answer.follow_ups:
            endpoint.send(msg)

    def _answer(self, cmd: Command) -> Answer:
        handler = self.handlers.get(cmd.command)
        if handler is None:
            self.unsupported += 1
            return Answer(UNSUPPORTED)
        if any(math.isinf(v) for v in cmd.params):
            self.notify(M.MAV_SEVERITY_WARNING, f"Command {cmd.command} denied: infinite parameter")
            return Answer(DENIED)
        try:
            return handler(cmd)
        except Exception:  # a handler bug must not stop the control loop
            log.exception("command %d failed", cmd.command)
            return Answer(FAILED)

    def _deny(self, text: str) -> Answer:
        self.notify(M.MAV_SEVERITY_WARNING, text)
        return Answer(DENIED)

    # --- flight ---------------------------------------------------------------------------------
    def arm_disarm(self, c: Command) -> Answer:
        now = self.now()
        force = c.given(2) and c.integer(2) == FORCE_ARM_MAGIC
        action = c.integer(1) if c.given(1) else None
        if action == 1:
            return Answer(self.commander.arm(now.t, now.estimate, force))
        if action == 0:
            return Answer(self.commander.disarm(now.t, force))
        return self._deny(f"Unsupported ARM_DISARM param: {c.p(1):.3f}")

    def takeoff(self, c: Command) -> Answer:
        """Below the minimum (MIS_TAKEOFF_ALT above home; MAVProxy's ``takeoff 3`` asks for 3 m AMSL)
        the commander raises the altitude to it, as PX4's navigator does; only an absurd height is refused."""
        altitude = None  # MIS_TAKEOFF_ALT
        if c.given(7):  # AMSL unless the frame says RELATIVE_ALT (COMMAND_LONG: AMSL, as PX4)
            frame = c.frame if c.frame in GLOBAL_RELATIVE_FRAMES else M.MAV_FRAME_GLOBAL
            altitude = height_above_home(frame, c.p(7), self.home)
            if altitude > MAX_HEIGHT_M:
                return self._deny(f"Takeoff denied: altitude {altitude:.1f} m above home")
        yaw = flip_yaw(math.radians(c.p(4))) if c.given(4) else None
        now = self.now()
        return Answer(self.commander.takeoff(now.t, now.estimate, altitude, yaw))

    def land(self, c: Command) -> Answer:
        if not self.commander.armed:
            return self._deny("Land denied: disarmed")
        now = self.now()
        return Answer(self.commander.land(now.t, now.estimate))

    def return_to_launch(self, c: Command) -> Answer:
        if not self.commander.armed or self.commander.landed:
            return self._deny("RTL denied: not flying")
        now = self.now()
        return Answer(self.commander.set_mode(FlightMode.RTL, now.t, now.estimate))

    def set_mode(self, c: Command) -> Answer:
        if not c.given(1) or not (int(c.p(1)) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return self._deny("Mode change denied: base mode without CUSTOM_MODE_ENABLED")
        if not c.given(2):
            return self._deny("Mode change denied: no main mode")
        main, sub = int(c.p(2)), (int(c.p(3)) if c.given(3) else 0)
        mode = mode_from_parts(main, sub)
        if mode is None:
            self.notify(M.MAV_SEVERITY_WARNING, f"Mode {main}/{sub} unsupported")
            return Answer(UNSUPPORTED)
        now = self.now()
        return Answer(self.commander.set_mode(mode, now.t, now.estimate))

    def reposition(self, c: Command) -> Answer:
        """DO_REPOSITION: hold at a new place.  COMMAND_LONG and the GLOBAL frames: p5/p6 lat/lon,
        p7 altitude AMSL (relative to home in GLOBAL_RELATIVE_ALT); LOCAL_NED: x, y, z in m (NED)."""
        frame = c.frame
        if frame is not None and frame not in REPOSITION_FRAMES:
            return Answer(UNSUPPORTED)
        change_mode = c.given(2) and int(c.p(2)) & M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
        if not change_mode and self.commander.mode != FlightMode.LOITER:
            return self._deny("Reposition denied: not in Hold (set CHANGE_MODE)")
        x = y = z = None
        if c.given(5) and c.given(6):
            if not is_local(frame) and not (-90.0 <= c.p(5) <= 90.0 and -180.0 <= c.p(6) <= 180.0):
                return self._deny("Reposition denied: latitude/longitude out of range")
            north, east = north_east(frame, c.p(5), c.p(6), self.home)
            if math.hypot(north, east) > MAX_RANGE_M:
                return self._deny("Reposition denied: too far from home")
            x, y = flip_xy(north, east)
        elif c.given(5) or c.given(6):
            return self._deny("Reposition denied: latitude without longitude")
        if c.given(7):
            z = height_above_home(frame, c.p(7), self.home)
            if not 0.0 <= z <= MAX_HEIGHT_M:
                return self._deny(f"Reposition denied: altitude {z:.1f} m above home")
        yaw = flip_yaw(math.radians(c.p(4))) if c.given(4) else None
        now = self.now()
        return Answer(self.commander.reposition(now.t, now.estimate, x, y, z, yaw))

    def mission_start(self, c: Command) -> Answer:
        """p1 the first item (-1 or NaN: the current one); one beyond the mission is DENIED, as PX4."""
        if c.given(1) and not -1 <= c.integer(1) < len(self.mission.items):
            return self._deny(f"Mission start denied: no item {c.integer(1)}")
        if c.given(1) and c.integer(1) >= 0:
            self.mission.current_seq = c.integer(1)
        now = self.now()
        return Answer(self.commander.set_mode(FlightMode.MISSION, now.t, now.estimate))

    # --- messages -------------------------------------------------------------------------------
    def set_message_interval(self, c: Command) -> Answer:
        """p1 message id, p2 interval µs: negative stops (PX4: any negative), 0 or NaN restores the
        link's default (compat facts §7).  As PX4: HEARTBEAT's rate is not for changing, and a message
        that is not there FAILS."""
        if not c.given(1):
            return Answer(DENIED)
        msg_id = c.integer(1)
        if msg_id == M.MAVLINK_MSG_ID_HEARTBEAT or not self.messages.supports(msg_id):
            return Answer(FAILED)
        interval = c.p(2) if c.given(2) else 0.0
        c.link.set_interval(msg_id, -1.0 if interval < 0 else interval, self.now().time_us)
        return Answer(ACCEPTED)

    def get_message_interval(self, c: Command) -> Answer:
        if not c.given(1):
            return Answer(DENIED)
        msg_id = c.integer(1)
        # MESSAGE_INTERVAL: 0 = not available here, -1 = available but not streaming
        interval = c.link.interval_us(msg_id) if self.messages.supports(msg_id) else 0
        return Answer(ACCEPTED, (M.MAVLink_message_interval_message(msg_id, interval),))

    def request_message(self, c: Command) -> Answer:
        """As PX4: a message that cannot be sent (not in quadpath, or not in pymavlink's dialect) is DENIED."""
        if not c.given(1):
            return Answer(DENIED)
        if not self.messages.supports(c.integer(1)):
            return Answer(DENIED)
        return self._emit(c.integer(1))

    def request_autopilot_capabilities(self, c: Command) -> Answer:
        return self._emit(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def _emit(self, msg_id: int) -> Answer:
        """The message after the ACK, as PX4 does; TEMPORARILY_REJECTED while there is nothing true to say."""
        if not self.messages.supports(msg_id):
            return Answer(UNSUPPORTED)
        msg = self.messages.build(msg_id)
        if msg is None:
            return Answer(TEMPORARILY_REJECTED)
        return Answer(ACCEPTED, (msg,))

    # --- quadpath -------------------------------------------------------------------------------
    def lockstep_client(self, c: Command) -> Answer:
        if not c.given(1):
            return Answer(DENIED)
        if c.p(1) >= 0.5:
            if not (c.given(2) and c.given(3)) or int(c.p(2)) != M.MAVLINK_MSG_ID_ODOMETRY or c.p(3) <= 0:
                return Answer(DENIED)
            return Answer(self.lockstep.register(c.link, c.address, int(c.p(3))))
        self.lockstep.unregister(CLIENT_FINISHED if c.given(4) and c.p(4) >= 0.5 else CLIENT_LEFT)
        return Answer(ACCEPTED)
