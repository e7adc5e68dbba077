"""The offboard link: the guidance's MAVLink connection to the autopilot's API port.

Like MAVSDK's ``udpin://127.0.0.1:14540`` it binds the API remote port; it writes to the autopilot's
API port (14580).  It keeps what the vehicle says about itself (``VehicleStatus``), hands out the
ODOMETRY samples as ``VehicleState`` records, and answers each one with commands and a setpoint
stamped with the sample's time (the lockstep contract, DESIGN §5).
"""

from __future__ import annotations

import logging
import math
import select
import time
from collections import deque
from dataclasses import dataclass, field

from quadpath_interfaces.actuator_controls import to_controls
from quadpath_interfaces.codec import messages as F
from quadpath_interfaces.frames import quaternion_to_euler
from quadpath_interfaces.mavlink import (
    CMD_LOCKSTEP_CLIENT,
    COMP_ONBOARD,
    LOOPBACK,
    UdpEndpoint,
    mavlink,
    statustext_messages,
)
from quadpath_interfaces.px4 import FlightMode, decode_custom_mode
from quadpath_interfaces.records import PositionYaw, ThrustTorque, VehicleState, VelocityAltitudeYaw
from quadpath_interfaces.signing import LINK_ID_GUIDANCE, LinkSigning, SigningClock, SigningKey
from quadpath_interfaces.tick_costs import TickCosts

log = logging.getLogger(__name__)
M = mavlink

#: type masks (a set bit = ignore), compat facts §5
#: what the guidance's flight loop spends its wall time on, per answered sample
ACTIVITIES = ("wait", "receive", "follow", "send", "status")
STOP_POLL_S = 0.2  # wall s: how soon a wait for a sample sees a stop (SIGTERM)
#: wall s a leaving client waits for the autopilot to acknowledge its unregistration.  The last answer
#: may be lost like any other; the autopilot then sends its sample again after SAMPLE_RESEND_S (0.25 s,
#: autopilot.lockstep), and a client already gone would leave it waiting until it dropped the client
#: as a miss
LEAVE_CONFIRM_S = 1.0
MASK_VELOCITY_XY_ALTITUDE_YAW = 2531  # vx, vy, z, yaw
MASK_POSITION_YAW = 2552  # x, y, z, yaw

#: the autopilot's streams this client does not read: turned off to save both sides the work
UNUSED_STREAMS = (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                  M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                  M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_ATTITUDE_TARGET,
                  M.MAVLINK_MSG_ID_GPS_RAW_INT, M.MAVLINK_MSG_ID_BATTERY_STATUS, M.MAVLINK_MSG_ID_MISSION_CURRENT,
                  M.MAVLINK_MSG_ID_SYS_STATUS)


class LinkLost(RuntimeError):
    """The autopilot stopped talking."""


@dataclass
class VehicleStatus:
    """What the autopilot has told us, as of the last message read."""

    connected: bool = False
    armed: bool = False
    mode: FlightMode | None = None
    landed_state: int = 0
    acks: dict = field(default_factory=dict)  # command id -> MAV_RESULT of the latest ACK
    params: dict = field(default_factory=dict)  # name -> value of the latest PARAM_VALUE
    home: tuple[float, float, float] | None = None  # lat, lon, alt
    messages: list = field(default_factory=list)  # STATUSTEXT texts


def state_from_odometry(msg) -> VehicleState:
    """ODOMETRY (LOCAL_NED pose, BODY_FRD velocity) -> paper-frame state."""
    euler = quaternion_to_euler(*msg.q)
    return VehicleState.from_ned(msg.time_usec * 1e-6, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz),
                                 (msg.rollspeed, msg.pitchspeed, msg.yawspeed), euler)


class OffboardLink:
    def __init__(self, bind_port: int, autopilot_port: int | None, target_system: int = 1, system_id: int = 1,
                 airframe=None, signing_key: SigningKey | None = None):
        """``autopilot_port`` None: learn it from the autopilot's first datagram (as MAVSDK's udpin://).
        ``signing_key``: sign everything and accept only what is signed with it (the autopilot's key)."""
        remote = None if autopilot_port is None else (LOOPBACK, autopilot_port)
        self.endpoint = UdpEndpoint((LOOPBACK, bind_port), remote, system_id, COMP_ONBOARD,
                                    latch=autopilot_port is None, name="offboard")
        if signing_key is not None:
            self.endpoint.use_signing(LinkSigning(signing_key.secret, SigningClock(signing_key.timestamp),
                                                  LINK_ID_GUIDANCE))
        self.target = (target_system, M.MAV_COMP_ID_AUTOPILOT1)
        self.status = VehicleStatus()
        self.airframe = airframe
        self.lockstep = False
        self.stop_waiting = False  # set by a signal handler: a wait for a sample ends within STOP_POLL_S
        self._inbox: deque = deque()
        self.costs = TickCosts(ACTIVITIES)  # wall time per activity of the flight loop, for quadpath bench
        self._last_heartbeat_t = -math.inf
        self._texts_sent = 0
        self._last_answer: tuple[int, list] | None = None  # (sample stamp µs, the messages that answered it)
        self.answers_resent = 0

    # --- receiving ------------------------------------------------------------------------------
    def _read(self) -> None:
        """Queue what has arrived.  Messages are applied in arrival order, up to the next sample, so
        a decision at a sample depends only on what the autopilot said before that sample."""
        for msg in self.endpoint.receive():
            if msg.get_srcSystem() == self.target[0]:
                self._inbox.append(msg)

    def _apply(self, msg) -> None:
        st = self.status
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == self.target[1]:
            st.connected = True
            st.armed = bool(msg.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
            st.mode = decode_custom_mode(msg.custom_mode)
        elif kind == "COMMAND_ACK":
            st.acks[msg.command] = msg.result
        elif kind == "EXTENDED_SYS_STATE":
            st.landed_state = msg.landed_state
        elif kind == "PARAM_VALUE":
            st.params[_text(msg.param_id)] = msg.param_value
        elif kind == "HOME_POSITION":
            st.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif kind == "STATUSTEXT":
            st.messages.append(_text(msg.text))
            log.info("vehicle: %s", _text(msg.text))

    def _apply_until_sample(self):
        """Apply queued messages in order; return the first ODOMETRY (or None)."""
        inbox = self._inbox
        while inbox:
            msg = inbox.popleft()
            if msg.get_type() == "ODOMETRY":
                if self._answered_already(msg):
                    continue
                return msg
            self._apply(msg)
        return None

    def _answered_already(self, sample) -> bool:
        """A sample sent again (autopilot.lockstep: our answer, or the sample, was lost) is answered again
        with the same messages, framed anew (new sequence numbers and signatures), and not flown twice."""
        last = self._last_answer
        if not self.lockstep or last is None or int(sample.time_usec) != last[0]:
            return False
        self.endpoint.send_all(last[1], max_datagram=65000)
        self.answers_resent += 1
        log.info("the sample of t=%.3f s came again: answered again", last[0] * 1e-6)
        return True

    def poll(self, timeout_s: float, keep: tuple[str, ...] = ()) -> list:
        """Set-up only: read for up to ``timeout_s``, apply what arrived and return the messages whose
        type is in ``keep``.  Samples are dropped, except those after the lockstep registration's ACK:
        from there on every sample must be answered, so they stay queued for ``next_sample``."""
        kept = []
        if select.select([self.endpoint.sock], [], [], max(timeout_s, 0.0))[0]:
            self._read()
        inbox = self._inbox
        while inbox and not self.lockstep:
            msg = inbox.popleft()
            kind = msg.get_type()
            if kind in keep:
                kept.append(msg)
            elif kind != "ODOMETRY":
                self._apply(msg)
                if kind == "COMMAND_ACK" and msg.command == CMD_LOCKSTEP_CLIENT \
                        and msg.result == M.MAV_RESULT_ACCEPTED:
                    self.lockstep = True
        return kept

    def connect(self, timeout_s: float = 30.0) -> None:
        """Say hello until the autopilot's heartbeat arrives (wall time).  And ask for one
        (REQUEST_MESSAGE): an autopilot holding simulated time for its lockstep client sends its own once
        a wall second only, and every flight would start waiting up to a second for it."""
        deadline = time.perf_counter() + timeout_s
        while not self.status.connected:
            if time.perf_counter() > deadline:
                raise LinkLost(f"no autopilot heartbeat within {timeout_s} s")
            self.endpoint.send_all([self._heartbeat(),
                                    self.command_message(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HEARTBEAT)])
            self.poll(0.2)
        log.info("autopilot connected")

    def command_now(self, command: int, *params: float, timeout_s: float = 5.0) -> int:
        """A command outside lockstep (set-up): send, resend, and wait for its ACK on wall time."""
        p = list(params) + [0.0] * (7 - len(params))
        self.status.acks.pop(command, None)
        deadline = time.perf_counter() + timeout_s
        while command not in self.status.acks:
            if time.perf_counter() > deadline:
                raise LinkLost(f"no ACK for command {command}")
            self.endpoint.send(self.command_message(command, *p))
            end = time.perf_counter() + 0.5
            while command not in self.status.acks and time.perf_counter() < end:
                self.poll(end - time.perf_counter())
        return self.status.acks[command]

    def configure_streams(self, sample_interval_us: int) -> None:
        for msg_id in UNUSED_STREAMS:
            self.command_now(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, -1)
        self.command_now(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ODOMETRY, sample_interval_us)

    def register_lockstep(self, sample_interval_us: int) -> None:
        """Register (or register again, with another interval) as the lockstep client."""
        self.lockstep = False
        result = self.command_now(CMD_LOCKSTEP_CLIENT, 1, M.MAVLINK_MSG_ID_ODOMETRY, sample_interval_us)
        if result != M.MAV_RESULT_ACCEPTED:
            raise LinkLost(f"the autopilot refused the lockstep registration ({result})")
        # ``poll`` switched to lockstep the moment it applied the ACK

    def next_sample(self, timeout_s: float) -> VehicleState:
        """The next ODOMETRY sample as a state (wall-time bound: the autopilot may be gone)."""
        state = self.try_sample(timeout_s)
        if state is None:
            raise LinkLost("stopped while waiting for telemetry" if self.stop_waiting
                           else f"no telemetry for {timeout_s} s")
        return state

    def try_sample(self, timeout_s: float) -> VehicleState | None:
        """The next sample, or None after ``timeout_s`` (a paused simulation sends none)."""
        deadline = time.perf_counter() + timeout_s
        while True:
            sample = self._apply_until_sample()
            if sample is not None:
                if not self.lockstep:  # real time: skip to the newest sample
                    self._read()
                    while any(m.get_type() == "ODOMETRY" for m in self._inbox):
                        sample = self._apply_until_sample()
                return state_from_odometry(sample)
            remaining = deadline - time.perf_counter()
            if remaining <= 0 or self.stop_waiting:
                return None
            # in slices: select resumes its wait after a signal handler (PEP 475), so a stop must be looked at
            ready = select.select([self.endpoint.sock], [], [], min(remaining, STOP_POLL_S))[0]
            self.costs.mark("wait")
            if ready:
                self._read()
                self.costs.mark("receive")

    # --- sending --------------------------------------------------------------------------------
    def _heartbeat(self):
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0,
                                           M.MAV_STATE_ACTIVE, 3)

    def command_message(self, command: int, *params: float):
        p = list(params) + [0.0] * (7 - len(params))
        return M.MAVLink_command_long_message(*self.target, command, 0, *p[:7])

    def param_set_message(self, name: str, value: float):
        return M.MAVLink_param_set_message(*self.target, name.encode(), float(value), M.MAV_PARAM_TYPE_REAL32)

    def statustext_messages(self, severity: int, text: str) -> list:
        """A STATUSTEXT for the pilot (the autopilot forwards it to its ground-station links)."""
        self._texts_sent += 1
        return statustext_messages(severity, text, self._texts_sent)

    def setpoint_message(self, stamp_us: int, setpoint):
        if isinstance(setpoint, ThrustTorque):
            return F.MAVLink_set_actuator_control_target_message(stamp_us, 0, *self.target,
                                                                 to_controls(setpoint, self.airframe))
        if isinstance(setpoint, VelocityAltitudeYaw):
            vx, vy, z, yaw = setpoint.to_ned()
            return F.MAVLink_set_position_target_local_ned_message(
                stamp_us // 1000, *self.target, M.MAV_FRAME_BODY_NED, MASK_VELOCITY_XY_ALTITUDE_YAW,
                0.0, 0.0, z, vx, vy, 0.0, 0.0, 0.0, 0.0, yaw, 0.0)
        if isinstance(setpoint, PositionYaw):
            n, e, d, yaw = setpoint.to_ned()
            return F.MAVLink_set_position_target_local_ned_message(
                stamp_us // 1000, *self.target, M.MAV_FRAME_LOCAL_NED, MASK_POSITION_YAW,
                n, e, d, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, yaw, 0.0)
        raise TypeError(f"not a setpoint: {setpoint!r}")

    def answer(self, state: VehicleState, messages: list, setpoint) -> None:
        """Everything for this sample in one datagram, the setpoint last (it closes the batch)."""
        stamp_us = int(round(state.t * 1e6))
        out = list(messages)
        if state.t - self._last_heartbeat_t >= 1.0:  # 1 Hz on simulated time
            out.insert(0, self._heartbeat())
            self._last_heartbeat_t = state.t
        out.append(self.setpoint_message(stamp_us, setpoint))
        self.endpoint.send_all(out, max_datagram=65000)
        self._last_answer = (stamp_us, out)

    def reply(self, state: VehicleState, messages: list, setpoint, last: bool = False, run_over: bool = False) -> None:
        """Answer a sample (``setpoint`` None: send ``messages`` alone, answering nothing)."""
        if setpoint is None:
            if messages:
                self.endpoint.send_all(messages, max_datagram=65000)
        elif last:
            self.leave_lockstep(state, messages, setpoint, run_over=run_over)
        else:
            self.answer(state, messages, setpoint)

    def leave_lockstep(self, state: VehicleState, messages: list, setpoint,
                       confirm_s: float = LEAVE_CONFIRM_S, run_over: bool = False) -> None:
        """The last answer.  In lockstep it carries the unregistration (the autopilot applies it on
        arrival), and the client stays until the autopilot acknowledges it, answering the sample
        again if it comes again (that answer was lost), for up to ``confirm_s`` of wall time.
        ``run_over``: the flight is over and the run may end with it (CMD_LOCKSTEP_CLIENT param4)."""
        if not self.lockstep:
            self.answer(state, list(messages), setpoint)
            return
        self.status.acks.pop(CMD_LOCKSTEP_CLIENT, None)  # the registration's
        leave = self.command_message(CMD_LOCKSTEP_CLIENT, 0, 0, 0, 1.0 if run_over else 0.0)
        self.answer(state, [*messages, leave], setpoint)
        if not self._await_unregistration(time.perf_counter() + confirm_s):
            log.warning("the autopilot did not acknowledge the lockstep unregistration within %.1f s", confirm_s)
        self.lockstep = False

    def _await_unregistration(self, deadline: float) -> bool:
        while True:
            sample = self._apply_until_sample()  # a sample that comes again is answered again in there
            if CMD_LOCKSTEP_CLIENT in self.status.acks:
                return True
            if sample is not None:  # a newer sample: the autopilot went on without us
                return False
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                return False
            if select.select([self.endpoint.sock], [], [], min(remaining, STOP_POLL_S))[0]:
                self._read()

    def close(self) -> None:
        self.endpoint.close()


def _text(value) -> str:
    if isinstance(value, bytes):
        value = value.decode("ascii", errors="replace")
    return str(value).split("\x00", 1)[0]
