"""COMMAND_LONG and COMMAND_INT (compat facts §7): one handler per command, each answered with
COMMAND_ACK and the right MAV_RESULT; commands quadpath does not implement get UNSUPPORTED.
NaN parameters mean "default"."""

from __future__ import annotations

import logging
import math
from typing import NamedTuple

from wire.frames import flip
from wire.mavlink import CMD_LOCKSTEP_CLIENT, mavlink
from wire.px4 import FlightMode, mode_from_parts

log = logging.getLogger(__name__)
M = mavlink

ACCEPTED, DENIED, UNSUPPORTED, FAILED = (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED,
                                          M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_FAILED)
INT32_MAX = 2**31 - 1


class Command(NamedTuple):
    """A command with its parameters normalised: p5/p6 as float degrees (or metres), NaN = unset."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    frame: int | None  # COMMAND_INT only
    link: object
    sender: tuple[int, int]  # system, component

    def p(self, i: int) -> float:
        return self.params[i - 1]

    def given(self, i: int) -> bool:
        v = self.params[i - 1]
        return v == v and not math.isinf(v)


def from_message(msg, link) -> Command:
    if msg.get_type() == "COMMAND_INT":
        x = float("nan") if msg.x == INT32_MAX else msg.x
        y = float("nan") if msg.y == INT32_MAX else msg.y
        scale = 1e-7 if msg.frame not in (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED) else 1e-4
        params = (msg.param1, msg.param2, msg.param3, msg.param4, x * scale, y * scale, msg.z)
        return Command(msg.command, params, msg.frame, link, (msg.get_srcSystem(), msg.get_srcComponent()))
    params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
    return Command(msg.command, params, None, link, (msg.get_srcSystem(), msg.get_srcComponent()))


class CommandHandler:
    """Dispatches commands to the flight controller ``fc``."""

    def __init__(self, fc):
        self.fc = fc
        self.handlers = {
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
            M.MAV_CMD_GET_HOME_POSITION: lambda c: self._emit(c, M.MAVLINK_MSG_ID_HOME_POSITION),
            M.MAV_CMD_MISSION_START: self.mission_start,
            CMD_LOCKSTEP_CLIENT: self.lockstep_client,
        }
        self.unsupported = 0

    def handle(self, msg, link) -> None:
        fc = self.fc
        if msg.target_system != fc.system_id or msg.target_component not in (0, fc.component_id):
            return  # not for us: PX4 does not answer either
        cmd = from_message(msg, link)
        if msg.get_type() == "COMMAND_LONG" and msg.param5 == INT32_MAX and msg.param6 == INT32_MAX:
            result = DENIED  # PX4: COMMAND_LONG carrying COMMAND_INT's "unset" marker
        else:
            handler = self.handlers.get(cmd.command)
            if handler is None:
                self.unsupported += 1
                result = UNSUPPORTED
            else:
                try:
                    result = handler(cmd)
                except Exception:  # a handler bug must not stop the control loop
                    log.exception("command %d failed", cmd.command)
                    result = FAILED
        link.endpoint.send(M.MAVLink_command_ack_message(cmd.command, result, 255, 0, *cmd.sender))
        fc.after_command(cmd, result)

    # --- flight ---------------------------------------------------------------------------------
    def arm_disarm(self, c: Command) -> int:
        fc = self.fc
        force = c.given(2) and int(c.p(2)) == 21196
        if not c.given(1):
            return DENIED
        if c.p(1) >= 0.5:
            return fc.commander.arm(fc.t, fc.estimate, force)
        return fc.commander.disarm(fc.t, force)

    def takeoff(self, c: Command) -> int:
        fc = self.fc
        altitude = c.p(7) - fc.home.alt_m if c.given(7) else None  # param7 is AMSL
        yaw = -math.radians(c.p(4)) if c.given(4) else None
        return fc.commander.takeoff(fc.t, fc.estimate, altitude, yaw)

    def land(self, c: Command) -> int:
        return self.fc.commander.land(self.fc.t, self.fc.estimate)

    def return_to_launch(self, c: Command) -> int:
        fc = self.fc
        if not fc.commander.armed or fc.commander.landed:
            return DENIED
        return fc.commander.set_mode(FlightMode.RTL, fc.t, fc.estimate)

    def set_mode(self, c: Command) -> int:
        fc = self.fc
        if not c.given(1) or not (int(c.p(1)) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return DENIED
        if not c.given(2):
            return DENIED
        main, sub = int(c.p(2)), (int(c.p(3)) if c.given(3) else 0)
        mode = mode_from_parts(main, sub)
        if mode is None:
            fc.notify(M.MAV_SEVERITY_WARNING, f"Mode {main}/{sub} unsupported")
            return UNSUPPORTED
        return fc.commander.set_mode(mode, fc.t, fc.estimate)

    def reposition(self, c: Command) -> int:
        fc = self.fc
        x = y = z = None
        if c.given(5) and c.given(6):
            if c.frame in (M.MAV_FRAME_LOCAL_NED,):
                north, east = c.p(5), c.p(6)
            else:
                north, east, _ = fc.home.to_local(c.p(5), c.p(6), fc.home.alt_m)
            x, y, _ = flip(north, east, 0.0)
        if c.given(7):
            rel = c.frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
            z = c.p(7) if rel else c.p(7) - fc.home.alt_m
        yaw = -math.radians(c.p(4)) if c.given(4) else None
        return fc.commander.reposition(fc.t, fc.estimate, x, y, z, yaw)

    def mission_start(self, c: Command) -> int:
        fc = self.fc
        if c.given(1) and 0 <= int(c.p(1)) < len(fc.mission.items):
            fc.mission.current_seq = int(c.p(1))
        return fc.commander.set_mode(FlightMode.MISSION, fc.t, fc.estimate)

    # --- messages -------------------------------------------------------------------------------
    def set_message_interval(self, c: Command) -> int:
        if not (c.given(1) and c.given(2)):
            return DENIED
        msg_id = int(c.p(1))
        if msg_id not in self.fc.telemetry.builders:
            return UNSUPPORTED
        c.link.set_interval(msg_id, c.p(2), self.fc.time_us)
        return ACCEPTED

    def get_message_interval(self, c: Command) -> int:
        if not c.given(1):
            return DENIED
        msg_id = int(c.p(1))
        interval = c.link.interval_us(msg_id) if msg_id in self.fc.telemetry.builders else 0
        c.link.endpoint.send(M.MAVLink_message_interval_message(msg_id, interval))
        return ACCEPTED

    def request_message(self, c: Command) -> int:
        if not c.given(1):
            return DENIED
        return self._emit(c, int(c.p(1)))

    def request_autopilot_capabilities(self, c: Command) -> int:
        return self._emit(c, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)

    def _emit(self, c: Command, msg_id: int) -> int:
        """Answer now (after the ACK, as PX4 does)."""
        msg = self.fc.telemetry.build(msg_id)
        if msg is None:
            return UNSUPPORTED if msg_id not in self.fc.telemetry.builders else M.MAV_RESULT_TEMPORARILY_REJECTED
        self.fc.after_ack(c.link, msg)
        return ACCEPTED

    # --- quadpath -------------------------------------------------------------------------------
    def lockstep_client(self, c: Command) -> int:
        fc = self.fc
        if not c.given(1):
            return DENIED
        if c.p(1) >= 0.5:
            if not (c.given(2) and c.given(3)) or int(c.p(2)) != M.MAVLINK_MSG_ID_ODOMETRY or c.p(3) <= 0:
                return DENIED
            return fc.register_lockstep_client(c.link, int(c.p(3)))
        fc.unregister_lockstep_client("client left")
        return ACCEPTED
