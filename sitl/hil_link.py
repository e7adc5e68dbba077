"""The simulator's side of PX4's simulator protocol, over UDP 127.0.0.1:4560 (compat facts §1).

The autopilot connects by sending a HEARTBEAT.  Each HIL step the simulator sends its sensor
messages (HIL_SENSOR last), waits for HIL_ACTUATOR_CONTROLS with the same time_usec, steps the
physics and sends the next sensors — the PX4 lockstep contract (DESIGN §5).  Whatever the autopilot
does not wait for (the truth log's row, the zenoh truth stream) is done after the sensors are sent,
while the autopilot computes on the other core.  In real-time mode it also
paces the steps to the wall clock (× a speed factor).  Nothing else advances simulated time.

An autopilot that stops answering stops the simulation where it is: the step waits (its sensors sent
again every ``reply_timeout_s``).  One that still heartbeats is holding time; one silent for
AUTOPILOT_LOSS_S is lost: the truth log is flushed to its last step, and SIGTERM ends the process
cleanly (exit 0) with the log closed and the summary written.
"""

from __future__ import annotations

import json
import logging
import select
import time
from dataclasses import dataclass, field
from pathlib import Path

from quadpath_interfaces.mavlink import SocketWaiter, UdpEndpoint, mavlink
from quadpath_interfaces.tick_costs import TickCosts
from sitl.sensors import SensorSuite
from sitl.simulation import Simulation

log = logging.getLogger(__name__)

ARMED_FLAG = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
#: wall s with nothing at all from the autopilot (no answer, no heartbeat) before it counts as lost: an
#: autopilot holding time (for its lockstep client) still heartbeats once a wall second
AUTOPILOT_LOSS_S = 1.5
LOSS_CHECK_S = 0.25  # wall s between looks at the silence while a step waits
#: what one HIL step's wall time is spent on (``quadpath bench`` prints them per tick)
ACTIVITIES = ("physics", "sensors", "encode", "send", "wait", "receive", "truth", "control_plane")


@dataclass
class RunLimits:
    """When the simulator ends a run by itself (both in simulated seconds; None = never)."""

    end_after_disarm_s: float | None = None  # after the vehicle, having been armed, disarms
    max_sim_time_s: float | None = None


@dataclass
class PacingStats:
    started_wall: float | None = None
    steps: int = 0
    resends: int = 0
    resends_running: int = 0  # of those, after the autopilot's first answer: a stalled lockstep chain
    costs: TickCosts = field(default_factory=lambda: TickCosts(ACTIVITIES))

    def summary(self, sim: Simulation) -> dict:
        wall = (time.perf_counter() - self.started_wall) if self.started_wall else 0.0
        costs = self.costs.summary()
        physics = costs["us_per_tick"]["physics"]
        return {
            "sim_time_s": sim.t,
            "wall_time_s": wall,
            "realtime_factor": sim.t / wall if wall > 0 else None,
            "hil_steps": self.steps,
            "sensor_resends": self.resends,
            "sensor_resends_running": self.resends_running,
            "physics_us_per_step": physics / sim.physics_per_hil if physics is not None else None,
            "tick_costs": costs,
        }


class HilServer:
    def __init__(self, sim: Simulation, endpoint: UdpEndpoint, sensors: SensorSuite, recorder,
                 control_plane=None, lockstep: bool = True, speed: float = 1.0,
                 limits: RunLimits | None = None, summary_path: Path | None = None,
                 reply_timeout_s: float = 1.0, spin_s: float = 0.0):
        self.sim = sim
        self.link = endpoint
        self.sensors = sensors
        self.recorder = recorder
        self.control = control_plane
        self.lockstep = lockstep
        self.speed = speed
        self.limits = limits or RunLimits()
        self.summary_path = summary_path
        self.reply_timeout = reply_timeout_s
        self.reply_waiter = SocketWaiter(spin_s)  # the actuator reply: poll before sleeping
        self.paused = False
        self.pause_at: float | None = None  # simulated time at which to pause by itself
        self.ground_truth_every = 1  # HIL_STATE_QUATERNION every step unless the autopilot asks otherwise
        self.stats = PacingStats()
        self._was_armed = False
        self._disarmed_at: float | None = None
        self._autopilot_seen = False
        self._heard_wall = 0.0  # the last datagram from the autopilot (wall clock)
        self._heartbeat_wall = 0.0  # its last HEARTBEAT
        self._unrecorded = None  # the last step's truth row, written once the next sensors are out
        self.finished = False

    # --- the loop -------------------------------------------------------------------------------
    def run(self) -> None:
        log.info("simulator waiting for an autopilot on udp %s:%d", *self.link.sock.getsockname())
        while not self._autopilot_seen and not self.finished:
            self._service(timeout=0.05)
        pace_origin_wall = time.perf_counter()
        pace_origin_sim = self.sim.t
        while not self.finished:
            if self.paused:
                self._service(timeout=0.05)
                pace_origin_wall, pace_origin_sim = time.perf_counter(), self.sim.t
                continue
            if not self.lockstep:  # real time: wait for this step's moment on the wall clock
                due = pace_origin_wall + (self.sim.t - pace_origin_sim) / self.speed
                while (delay := due - time.perf_counter()) > 0 and not self.paused:
                    self._service(timeout=delay)
            if self.paused:
                continue
            obs = self._exchange()
            if self.finished:
                break
            costs = self.stats.costs
            # the row is complete now (this step's state and the commands just applied); it is written
            # after the next step's sensors are sent, while the autopilot computes (off the critical path)
            self._unrecorded = self.sim.truth_row(obs)
            costs.mark("truth")
            self.sim.advance()
            costs.mark("physics")
            costs.tick()
            self.stats.steps += 1
            self._check_limits()
        self.finish()

    def _exchange(self):
        """Send this step's sensors and wait for the matching actuator message; return the step's
        observation (for the truth log)."""
        sim, costs, link = self.sim, self.stats.costs, self.link
        obs = sim.observe()
        msgs = self.sensors.messages(sim.hil_step, obs, self.ground_truth_every)
        costs.mark("sensors")
        frames = [link.frame(m) for m in msgs]
        costs.mark("encode")
        link.send_frames(frames)
        costs.mark("send")
        sent = asked = time.perf_counter()
        self._record_unrecorded()  # while the autopilot computes
        self.recorder.publish_pending(sim.t)
        costs.mark("truth")
        lost = held = False
        while not self.finished:
            reply = self._service(timeout=min(self.reply_timeout, LOSS_CHECK_S), want_actuators_for=sim.t_us)
            if reply is not None:
                if lost:
                    log.info("the autopilot answers again (t=%.3f s)", sim.t)
                if self.stats.started_wall is None:
                    self.stats.started_wall = time.perf_counter()
                    costs.restart()  # the run starts at the autopilot's first answer
                armed = bool(reply.mode & ARMED_FLAG)
                sim.apply_actuators(reply.controls, armed)
                self._track_arming(armed)
                return obs
            now = time.perf_counter()
            if now - sent >= self.reply_timeout:
                self.stats.resends += 1
                if self.stats.started_wall is not None:  # not the wait for the autopilot's first answer
                    self.stats.resends_running += 1
                link.send_frames(frames)  # the autopilot may have restarted or dropped a datagram
                sent = now
                if not held and not lost and self._heartbeat_wall > asked:
                    held = True
                    log.info("the autopilot holds t=%.3f s (it still sends heartbeats)", sim.t)
            if not lost and now - max(self._heard_wall, asked) >= AUTOPILOT_LOSS_S:
                lost = True  # time stops here; the log holds every step taken, whatever happens next
                self.recorder.flush()
                log.warning("autopilot lost: nothing from it for %.1f s at t=%.3f s; stepping stopped, "
                            "truth log complete to its last step (%d rows)", AUTOPILOT_LOSS_S, sim.t,
                            self.recorder.rows)

    def _record_unrecorded(self) -> None:
        """Write the last step's truth row, held back so that the next sensors go out first.  Called
        before anything else may touch the log (a control-plane reset rotates it, a pause, the end)."""
        if self._unrecorded is not None:
            self.recorder.record(self._unrecorded)
            self._unrecorded = None

    def _service(self, timeout: float, want_actuators_for: int | None = None):
        """Read the link and the control plane for at most ``timeout`` s; return a matching reply."""
        self._record_unrecorded()  # a control-plane op (a log rotation, a status) sees every step taken
        deadline = time.perf_counter() + timeout
        costs = self.stats.costs
        while True:
            if self.control is not None:
                self.control.poll(self)
                costs.mark("control_plane")
            slice_s = max(0.0, min(deadline - time.perf_counter(), 0.05))
            if want_actuators_for is not None:
                readable = self.reply_waiter.wait([self.link.sock], slice_s)
            else:
                readable = select.select([self.link.sock], [], [], slice_s)[0]
            costs.mark("wait")
            if readable:
                self._heard_wall = time.perf_counter()
                for msg in self.link.receive():
                    got = self._handle(msg, want_actuators_for)
                    if got is not None:
                        costs.mark("receive")
                        return got
                costs.mark("receive")
            if time.perf_counter() >= deadline or self.finished:
                return None

    def _handle(self, msg, want_actuators_for):
        kind = msg.get_type()
        if kind == "HIL_ACTUATOR_CONTROLS":
            self._autopilot_seen = True
            if want_actuators_for is not None and msg.time_usec == want_actuators_for:
                return msg
        elif kind == "HEARTBEAT":
            self._heartbeat_wall = time.perf_counter()
            if not self._autopilot_seen:
                log.info("autopilot connected (sys %d)", msg.get_srcSystem())
            self._autopilot_seen = True
        elif kind == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._set_interval(msg)
        return None

    def _set_interval(self, msg) -> None:
        result = mavlink.MAV_RESULT_ACCEPTED
        if int(msg.param1) == mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
            interval_us = msg.param2
            if interval_us < 0:
                self.ground_truth_every = 0
            elif interval_us == 0:
                self.ground_truth_every = 1
            else:
                self.ground_truth_every = max(round(interval_us / self.sim.hil_period_us), 1)
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        self.link.send(mavlink.MAVLink_command_ack_message(msg.command, result, 255, 0,
                                                           msg.get_srcSystem(), msg.get_srcComponent()))

    # --- ending ---------------------------------------------------------------------------------
    def _track_arming(self, armed: bool) -> None:
        if armed:
            self._was_armed, self._disarmed_at = True, None
        elif self._was_armed and self._disarmed_at is None:
            self._disarmed_at = self.sim.t

    def run_for(self, seconds: float) -> None:
        """Resume now and pause by itself after exactly ``seconds`` of simulated time."""
        self.pause_at = self.sim.t + seconds
        self.paused = False

    def _check_limits(self) -> None:
        lim, t = self.limits, self.sim.t
        if self.pause_at is not None and t >= self.pause_at - 1e-9:
            self.pause_at = None
            self.paused = True
        if lim.max_sim_time_s is not None and t >= lim.max_sim_time_s - 1e-9:
            log.info("simulated time limit %.1f s reached", lim.max_sim_time_s)
            self.finished = True
        if (lim.end_after_disarm_s is not None and self._disarmed_at is not None
                and t >= self._disarmed_at + lim.end_after_disarm_s - 1e-9):
            log.info("run ends %.1f s after disarm (t = %.3f s)", lim.end_after_disarm_s, t)
            self.finished = True

    def summary(self) -> dict:
        out = self.stats.summary(self.sim)
        out["truth_rows"] = self.recorder.rows
        out["reply_waits"] = self.reply_waiter.summary()
        return out

    def finish(self) -> None:
        self._record_unrecorded()
        self.recorder.close()
        summary = self.summary()
        if self.summary_path is not None:
            self.summary_path.parent.mkdir(parents=True, exist_ok=True)
            self.summary_path.write_text(json.dumps(summary, indent=2))
        log.info("simulation ended at t = %.3f s (%s× real time)", self.sim.t,
                 f"{summary['realtime_factor']:.1f}" if summary["realtime_factor"] else "-")
