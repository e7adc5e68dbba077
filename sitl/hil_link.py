"""The simulator's side of PX4's simulator protocol, over UDP 127.0.0.1:4560 (compat facts §1).

The autopilot connects by sending a HEARTBEAT.  Each HIL step the simulator sends its sensor
messages (HIL_SENSOR last), waits for HIL_ACTUATOR_CONTROLS with the same time_usec, steps the
physics and sends the next sensors — the PX4 lockstep contract (DESIGN §5).  Whatever the autopilot
does not wait for (the truth log's row, the zenoh truth stream) is done after the sensors are sent,
while the autopilot computes on the other core.  In real-time mode it also
paces the steps to the wall clock (× a speed factor).  In lockstep a ``max_speed`` caps the pace the
same way (as Gazebo's real-time factor does beside PX4's lockstep): each step waits for its wall
moment as well as for the autopilot's answer, so a flight can be watched, or given a known wall
length, and stay the same flight (sitl.pacing).  Nothing else advances simulated time.

Several vehicles share the world and its clock (quadpath_interfaces.fleet): each has its own
simulation, link (port 4560+i), sensors and truth log, and a step happens when every autopilot has
answered its sensors of that step — so the vehicles' positions belong to the same instants.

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
from typing import Any

from quadpath_interfaces.mavlink import HIL_FLAG_RUN_OVER, SocketWaiter, UdpEndpoint, mavlink
from quadpath_interfaces.tick_costs import TickCosts
from sitl.pacing import Pacer
from sitl.sensors import SensorSuite
from sitl.separation import SeparationMonitor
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


@dataclass(eq=False)
class Vehicle:
    """One vehicle of the world as the simulator serves it: its simulation, its autopilot's link, its
    sensors, truth record and control plane, and what the simulator knows of its autopilot.  The
    world's pause, resume and end (``paused``, ``pause_at``, ``finished``, ``run_for``) are the
    server's: a control plane given a vehicle pauses the whole world, as there is one clock."""

    name: str
    sim: Simulation
    link: UdpEndpoint
    sensors: SensorSuite
    recorder: Any  # sitl.truth.TruthRecorder
    control: Any = None  # sitl.control_plane.ControlPlane
    origin_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)  # its local frame's origin in the world's
    label: str = ""  # what its log lines start with ("" alone in the world, "quad1: " among several)
    server: Any = None  # the HilServer, set by it
    reply_waiter: SocketWaiter = field(default_factory=SocketWaiter)  # its actuator reply: poll, then sleep
    ground_truth_every: int = 1  # HIL_STATE_QUATERNION every step unless the autopilot asks otherwise
    was_armed: bool = False
    disarmed_at: float | None = None
    run_over: bool = False  # its autopilot's last actuator message asked to end the run (HIL_FLAG_RUN_OVER)
    autopilot_seen: bool = False
    heard_wall: float = 0.0  # the last datagram from its autopilot (wall clock)
    heartbeat_wall: float = 0.0  # its last HEARTBEAT
    unrecorded: Any = None  # the last step's truth row, written once the next sensors are out

    @property
    def paused(self) -> bool:
        return self.server.paused

    @paused.setter
    def paused(self, value: bool) -> None:
        self.server.paused = value

    @property
    def pause_at(self) -> float | None:
        return self.server.pause_at

    @pause_at.setter
    def pause_at(self, value: float | None) -> None:
        self.server.pause_at = value

    @property
    def finished(self) -> bool:
        return self.server.finished

    def run_for(self, seconds: float) -> None:
        self.server.run_for(seconds)


class HilServer:
    def __init__(self, vehicles: list[Vehicle], lockstep: bool = True, speed: float = 1.0,
                 limits: RunLimits | None = None, summary_path: Path | None = None,
                 reply_timeout_s: float = 1.0, spin_s: float = 0.0, separation: SeparationMonitor | None = None,
                 max_speed: float | None = None):
        """``separation``: watches the vehicles' distances each step (several vehicles only);
        ``max_speed``: in lockstep, no faster than this × real time (None: as fast as the answers come)."""
        self.vehicles = vehicles
        for v in vehicles:
            v.server = self
            v.reply_waiter = SocketWaiter(spin_s)
        self.sim = vehicles[0].sim  # the world's clock: every vehicle's simulation steps together
        self.separation = separation
        self.lockstep = lockstep
        self.speed = speed
        pace = speed if not lockstep else max_speed  # × real time the steps keep to (None: unpaced)
        self.pacer = None if pace is None else Pacer(pace, self.sim.hil_period_us * 1e-6, catch_up=not lockstep)
        self.limits = limits or RunLimits()
        self.summary_path = summary_path
        self.reply_timeout = reply_timeout_s
        self.paused = False
        self.pause_at: float | None = None  # simulated time at which to pause by itself
        self.stats = PacingStats()
        self.finished = False

    # --- the loop -------------------------------------------------------------------------------
    def run(self) -> None:
        for v in self.vehicles:
            log.info("%ssimulator waiting for an autopilot on udp %s:%d", v.label, *v.link.sock.getsockname())
        for v in self.vehicles:
            while not v.autopilot_seen and not self.finished:
                self._service(v, timeout=0.05)
        pacer = self.pacer
        if pacer is not None:
            pacer.restart(self.sim.t)
        while not self.finished:
            if self.paused:
                self._service_all(timeout=0.05)
                if pacer is not None:
                    pacer.restart(self.sim.t)
                continue
            if pacer is not None:  # real time, or a lockstep ceiling: wait for this step's wall moment
                while (delay := pacer.delay(self.sim.t)) > 0 and not self.paused:
                    self._service_all(timeout=delay)
                pacer.taking(self.sim.t)
            if self.paused:
                continue
            observations = self._exchange()
            if self.finished:
                break
            costs = self.stats.costs
            # the rows are complete now (this step's state and the commands just applied); they are written
            # after the next step's sensors are sent, while the autopilots compute (off the critical path)
            for v, obs in zip(self.vehicles, observations):
                v.unrecorded = v.sim.truth_row(obs)
            if self.separation is not None:
                self._watch_separation(observations)
            costs.mark("truth")
            for v in self.vehicles:
                v.sim.advance()
            costs.mark("physics")
            costs.tick()
            self.stats.steps += 1
            self._check_limits()
        self.finish()

    def _exchange(self) -> list:
        """Send this step's sensors to every autopilot, then wait for each one's matching actuator
        message; return the step's observations (for the truth logs)."""
        costs = self.stats.costs
        sent = []
        for v in self.vehicles:
            sim, link = v.sim, v.link
            obs = sim.observe()
            msgs = v.sensors.messages(sim.hil_step, obs, v.ground_truth_every)
            costs.mark("sensors")
            frames = [link.frame(m) for m in msgs]
            costs.mark("encode")
            sent.append((obs, frames))
        for v, (_, frames) in zip(self.vehicles, sent):  # all at once: the autopilots start together
            v.link.send_frames(frames)
        costs.mark("send")
        asked = time.perf_counter()
        self._record_unrecorded()  # while the autopilots compute
        for v in self.vehicles:
            v.recorder.publish_pending(v.sim.t)
        costs.mark("truth")
        observations = []
        for v, (obs, frames) in zip(self.vehicles, sent):  # in turn: the others' answers wait in their sockets
            if not self._await_actuators(v, frames, asked):
                break
            observations.append(obs)
        return observations

    def _await_actuators(self, v: Vehicle, frames: list, asked: float) -> bool:
        """Wait for ``v``'s actuator message of this step and apply it (False: the run finished first)."""
        sim, costs, link = v.sim, self.stats.costs, v.link
        sent = asked
        lost = held = False
        while not self.finished:
            reply = self._service(v, timeout=min(self.reply_timeout, LOSS_CHECK_S), want_actuators_for=sim.t_us)
            if reply is not None:
                if lost:
                    log.info("%sthe autopilot answers again (t=%.3f s)", v.label, sim.t)
                if self.stats.started_wall is None:
                    self.stats.started_wall = time.perf_counter()
                    costs.restart()  # the run starts at the autopilot's first answer
                armed = bool(reply.mode & ARMED_FLAG)
                sim.apply_actuators(reply.controls, armed)
                self._track_arming(v, armed)
                v.run_over = bool(reply.flags & HIL_FLAG_RUN_OVER)
                return True
            now = time.perf_counter()
            if now - sent >= self.reply_timeout:
                self.stats.resends += 1
                if self.stats.started_wall is not None:  # not the wait for the autopilot's first answer
                    self.stats.resends_running += 1
                link.send_frames(frames)  # the autopilot may have restarted or dropped a datagram
                sent = now
                if not held and not lost and v.heartbeat_wall > asked:
                    held = True
                    log.info("%sthe autopilot holds t=%.3f s (it still sends heartbeats)", v.label, sim.t)
            if not lost and now - max(v.heard_wall, asked) >= AUTOPILOT_LOSS_S:
                lost = True  # time stops here; the log holds every step taken, whatever happens next
                for other in self.vehicles:
                    other.recorder.flush()
                log.warning("%sautopilot lost: nothing from it for %.1f s at t=%.3f s; stepping stopped, "
                            "truth log complete to its last step (%d rows)", v.label, AUTOPILOT_LOSS_S, sim.t,
                            v.recorder.rows)
        return False

    def _service_all(self, timeout: float) -> None:
        """Read every vehicle's link and control plane for about ``timeout`` s (paused, or pacing)."""
        if len(self.vehicles) == 1:
            self._service(self.vehicles[0], timeout)
            return
        deadline = time.perf_counter() + timeout
        while True:
            for v in self.vehicles:
                self._service(v, 0.0)
            left = deadline - time.perf_counter()
            if left <= 0.0 or self.finished:
                return
            select.select([v.link.sock for v in self.vehicles], [], [], min(left, 0.05))

    def _record_unrecorded(self) -> None:
        """Write the last step's truth rows, held back so that the next sensors go out first.  Called
        before anything else may touch a log (a control-plane reset rotates it, a pause, the end)."""
        for v in self.vehicles:
            if v.unrecorded is not None:
                v.recorder.record(v.unrecorded)
                v.unrecorded = None

    def _service(self, v: Vehicle, timeout: float, want_actuators_for: int | None = None):
        """Read ``v``'s link and every control plane for at most ``timeout`` s; return a matching reply."""
        self._record_unrecorded()  # a control-plane op (a log rotation, a status) sees every step taken
        deadline = time.perf_counter() + timeout
        costs = self.stats.costs
        while True:
            for each in self.vehicles:
                if each.control is not None:
                    each.control.poll(each)
                    costs.mark("control_plane")
            slice_s = max(0.0, min(deadline - time.perf_counter(), 0.05))
            if want_actuators_for is not None:
                readable = v.reply_waiter.wait([v.link.sock], slice_s)
            else:
                readable = select.select([v.link.sock], [], [], slice_s)[0]
            costs.mark("wait")
            if readable:
                v.heard_wall = time.perf_counter()
                for msg in v.link.receive():
                    got = self._handle(v, msg, want_actuators_for)
                    if got is not None:
                        costs.mark("receive")
                        return got
                costs.mark("receive")
            if time.perf_counter() >= deadline or self.finished:
                return None

    def _handle(self, v: Vehicle, msg, want_actuators_for):
        kind = msg.get_type()
        if kind == "HIL_ACTUATOR_CONTROLS":
            v.autopilot_seen = True
            if want_actuators_for is not None and msg.time_usec == want_actuators_for:
                return msg
        elif kind == "HEARTBEAT":
            v.heartbeat_wall = time.perf_counter()
            if not v.autopilot_seen:
                log.info("%sautopilot connected (sys %d)", v.label, msg.get_srcSystem())
            v.autopilot_seen = True
        elif kind == "COMMAND_LONG" and msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._set_interval(v, msg)
        return None

    def _set_interval(self, v: Vehicle, msg) -> None:
        result = mavlink.MAV_RESULT_ACCEPTED
        if int(msg.param1) == mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
            interval_us = msg.param2
            if interval_us < 0:
                v.ground_truth_every = 0
            elif interval_us == 0:
                v.ground_truth_every = 1
            else:
                v.ground_truth_every = max(round(interval_us / v.sim.hil_period_us), 1)
        else:
            result = mavlink.MAV_RESULT_UNSUPPORTED
        v.link.send(mavlink.MAVLink_command_ack_message(msg.command, result, 255, 0,
                                                        msg.get_srcSystem(), msg.get_srcComponent()))

    def _watch_separation(self, observations) -> None:
        """The vehicles' world positions (origin + local NED) to the separation monitor."""
        positions = []
        for v, obs in zip(self.vehicles, observations):
            (n, e, d), (on, oe, od) = obs.position_ned, v.origin_ned
            positions.append((on + n, oe + e, od + d))
        self.separation.observe(self.sim.t, positions)

    # --- ending ---------------------------------------------------------------------------------
    def _track_arming(self, v: Vehicle, armed: bool) -> None:
        if armed:
            v.was_armed, v.disarmed_at = True, None
        elif v.was_armed and v.disarmed_at is None:
            v.disarmed_at = v.sim.t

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
        if all(v.run_over for v in self.vehicles):  # every autopilot's client has flown its flight
            log.info("run ends: every autopilot asked to end it (t = %.3f s)", t)
            self.finished = True
        if lim.end_after_disarm_s is not None:  # every vehicle that was armed has disarmed (one: that one)
            disarmed = [v.disarmed_at for v in self.vehicles if v.was_armed]
            if disarmed and None not in disarmed and t >= max(disarmed) + lim.end_after_disarm_s - 1e-9:
                log.info("run ends %.1f s after disarm (t = %.3f s)", lim.end_after_disarm_s, t)
                self.finished = True

    def summary(self) -> dict:
        out = self.stats.summary(self.sim)
        out["truth_rows"] = self.vehicles[0].recorder.rows
        out["reply_waits"] = self.vehicles[0].reply_waiter.summary()
        if len(self.vehicles) > 1:
            out["vehicles"] = [{"name": v.name, "origin_ned": list(v.origin_ned), "truth_rows": v.recorder.rows}
                               for v in self.vehicles]
        if self.separation is not None:
            out.update(self.separation.summary())
        return out

    def finish(self) -> None:
        self._record_unrecorded()
        for v in self.vehicles:
            v.recorder.close()
        summary = self.summary()
        if self.summary_path is not None:
            self.summary_path.parent.mkdir(parents=True, exist_ok=True)
            self.summary_path.write_text(json.dumps(summary, indent=2))
        log.info("simulation ended at t = %.3f s (%s× real time)", self.sim.t,
                 f"{summary['realtime_factor']:.1f}" if summary["realtime_factor"] else "-")
