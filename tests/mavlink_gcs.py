"""A pymavlink ground station for the MAVLink conformance tests, and a real-time sitl + autopilot
stack to point it at (what `quadpath up` starts).

Every wait is bounded twice: in simulated seconds, read from the vehicle's own time_boot_ms, and in
wall seconds, so a stalled stack fails a test instead of hanging it."""

from __future__ import annotations

import contextlib
import math
import os
import socket
import time
from collections import defaultdict

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

from quadpath_interfaces.mavlink import mavlink as M  # noqa: E402
from tools.launch import Stack  # noqa: E402

NAN = float("nan")
INT32_MAX = 2**31 - 1
GCS_SYSTEM, GCS_COMPONENT = 255, 190  # QGroundControl's ids
AUTOPILOT = (1, 1)
CHANGE_MODE_FLAG = M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE  # DO_REPOSITION param2: switch to Hold there
SPEED = 5.0  # real-time speed factor of the conformance stacks
WALL_MARGIN_S = 15.0  # start-up and scheduling slack on top of simulated time / SPEED
RECEIVE_BUFFER_BYTES = 1 << 22  # a few wall seconds of telemetry at SPEED, should a test look away


def wall_bound(sim_s: float, speed: float = SPEED) -> float:
    return sim_s / speed * 3.0 + WALL_MARGIN_S


class Gcs:
    """Listens where a link sends (udpin), answers to whoever it hears: a GCS or an SDK."""

    def __init__(self, port: int, system: int = GCS_SYSTEM, component: int = GCS_COMPONENT):
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=system,
                                               source_component=component)
        self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER_BYTES)
        self.mav = self.conn.mav
        self.sim_ms = 0
        self.last: dict[str, object] = {}
        self.texts: list[str] = []
        self.acks: list = []
        self.log: list = []  # (sim ms, message) of the types being recorded
        self.recording: set[str] = set()

    # --- receiving ------------------------------------------------------------------------------
    def _note(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if getattr(msg, "time_boot_ms", None) is not None and msg.get_srcComponent() == 1:
            self.sim_ms = max(self.sim_ms, msg.time_boot_ms)
        self.last[kind] = msg
        if kind == "STATUSTEXT":
            self.texts.append(msg.text)
        elif kind == "COMMAND_ACK":
            self.acks.append(msg)
        if kind in self.recording:
            self.log.append((self.sim_ms, msg))

    def recv(self, timeout: float = 0.1):
        msg = self.conn.recv_match(blocking=True, timeout=timeout)
        if msg is not None:
            self._note(msg)
        return msg

    def drain(self, at_most: int | None = None) -> None:
        """Read what is waiting (or ``at_most`` messages of it), without blocking."""
        read = 0
        while (at_most is None or read < at_most) and (msg := self.conn.recv_match(blocking=False)) is not None:
            self._note(msg)
            read += 1

    def pump(self, wall_s: float) -> None:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self.recv(min(0.05, max(end - time.monotonic(), 0.0)))

    def connect(self, wall_s: float = 20.0):
        """The autopilot's heartbeat, then ours: the link latches this station as its partner."""
        hb = self.wait_message("HEARTBEAT", lambda m: m.get_srcComponent() == 1, wall_s=wall_s)
        assert hb is not None, "no HEARTBEAT from the autopilot"
        self.heartbeat()
        assert self.wait_sim(lambda g: g.sim_ms > 0, 5.0), "no telemetry with time_boot_ms"
        return hb

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)

    def wait_message(self, kind: str, condition=None, wall_s: float = 5.0):
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            msg = self.recv(0.05)
            if msg is not None and msg.get_type() == kind and (condition is None or condition(msg)):
                return msg
        return None

    def wait_sim(self, condition, sim_s: float, speed: float = SPEED) -> bool:
        """Wait until ``condition(self)``: at most ``sim_s`` simulated seconds (and a wall bound)."""
        start = self.sim_ms
        wall_end = time.monotonic() + wall_bound(sim_s, speed)
        while time.monotonic() < wall_end:
            if condition(self):
                return True
            self.recv(0.05)
            if self.sim_ms - start > sim_s * 1000.0:
                return condition(self)
        return False

    def sleep_sim(self, sim_s: float, speed: float = SPEED) -> None:
        target = self.sim_ms + sim_s * 1000.0
        assert self.wait_sim(lambda g: g.sim_ms >= target, sim_s + 1.0, speed), "simulated time stood still"

    def record(self, kinds, sim_s: float, speed: float = SPEED) -> dict[str, list]:
        """The messages of ``kinds`` received over ``sim_s`` simulated seconds: type -> [(sim ms, msg)]."""
        self.recording, self.log = set(kinds), []
        self.sleep_sim(sim_s, speed)
        self.recording = set()
        out = defaultdict(list)
        for t, msg in self.log:
            out[msg.get_type()].append((t, msg))
        return out

    # --- commands -------------------------------------------------------------------------------
    def command(self, command: int, *params: float, frame: int | None = None, target=AUTOPILOT,
                wall_s: float = 3.0):
        """Send a command (COMMAND_INT when ``frame`` is given) and return its ACK, or None."""
        p = list(params) + [NAN] * (7 - len(params))
        self.drain()
        self.acks.clear()
        if frame is None:
            self.mav.command_long_send(*target, command, 0, *p)
        else:
            x, y = (INT32_MAX if math.isnan(v) else int(v) for v in (p[4], p[5]))  # COMMAND_INT's "unset"
            self.mav.command_int_send(*target, frame, command, 0, 0, *p[:4], x, y, p[6])
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self.recv(0.05)
            for ack in self.acks:
                if ack.command == command:
                    return ack
        return None

    def result(self, command: int, *params: float, **kw) -> int | None:
        ack = self.command(command, *params, **kw)
        return None if ack is None else ack.result

    def set_mode(self, mode) -> int | None:
        """DO_SET_MODE as MAVSDK sends it: base mode flags, main mode, sub mode (quadpath_interfaces.px4.FlightMode)."""
        armed = self.last.get("HEARTBEAT") is not None and self.last["HEARTBEAT"].base_mode & 128
        return self.result(M.MAV_CMD_DO_SET_MODE, 1 | (128 if armed else 0), mode.main, mode.sub)

    # --- vehicle state --------------------------------------------------------------------------
    @property
    def heartbeat_msg(self):
        return self.last.get("HEARTBEAT")

    @property
    def armed(self) -> bool:
        hb = self.heartbeat_msg
        return hb is not None and bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def custom_mode(self) -> int | None:
        hb = self.heartbeat_msg
        return None if hb is None else hb.custom_mode

    @property
    def height(self) -> float:
        lp = self.last.get("LOCAL_POSITION_NED")
        return math.nan if lp is None else -lp.z

    @property
    def position(self) -> tuple[float, float, float]:
        lp = self.last["LOCAL_POSITION_NED"]
        return lp.x, lp.y, lp.z

    def take_off(self, height: float = 2.5) -> None:
        """Arm, NAV_TAKEOFF with all parameters NaN (MIS_TAKEOFF_ALT), wait to be up there."""
        assert self.result(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert self.result(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
        assert self.wait_sim(lambda g: abs(g.height - height) < 0.3 and g.custom_mode == 0x03040000, 20.0), \
            f"take-off did not reach {height} m: {self.height:.2f} m, texts {self.texts}"

    def close(self) -> None:
        self.conn.close()


@contextlib.contextmanager
def realtime_stack(run_dir, *autopilot_args: str, speed: float = SPEED):
    """sitl + autopilot in real time × ``speed`` (what `quadpath up` starts), and a Gcs connected
    to the GCS link."""
    with Stack(run_dir) as stack:
        stack.start_sitl("--realtime", "--speed", str(speed))
        stack.start_autopilot(*autopilot_args)
        gcs = Gcs(stack.ports.gcs_remote)
        try:
            gcs.connect()
            yield stack, gcs
        finally:
            gcs.close()


def autopilot_log_clean(stack) -> bool:
    """No traceback in the autopilot's log: nothing it received crashed a handler."""
    return "Traceback" not in stack.processes["autopilot"].log_path.read_text()


def gcs_statustexts(tlog) -> list[str]:
    """Every STATUSTEXT the GCS link sent (tlog), chunks of one text joined (MAVLink 2 id, chunk_seq)."""
    log = mavutil.mavlink_connection(str(tlog))
    texts, chunks = [], {}
    try:
        while (msg := log.recv_match(type="STATUSTEXT")) is not None:
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            if getattr(msg, "id", 0):
                chunks.setdefault(msg.id, []).append(text)
            else:
                texts.append(text)
    finally:
        log.close()
    return texts + ["".join(parts) for parts in chunks.values()]
