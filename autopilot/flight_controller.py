"""The flight controller: the autopilot's one loop, driven by the simulator's clock.

Each HIL_SENSOR is a control tick at its time_usec (PX4's lockstep: that timestamp *is* the clock):

    estimate  ->  telemetry due now (the lockstep sample among it)
              ->  wait for the lockstep client's answers due by now, apply them
              ->  commander (modes, failsafes)  ->  cascade / allocator  ->  HIL_ACTUATOR_CONTROLS

Messages from ground stations and SDKs are handled as they arrive, between ticks; messages from the
registered lockstep client are held and applied at the tick they are due (autopilot.lockstep).

The flight controller owns the parts and wires them; each helper gets only what it needs.  Telemetry
builds messages from a VehicleSnapshot (one per tick, or a fresh one for a request between ticks);
command handlers act on the commander and mission and return (result, follow-up messages), which the
dispatcher sends ACK first; the mission protocol gets the mission store, a notifier, our ids and a
MISSION_CURRENT builder; a command names its sender's address, for the lockstep registration.
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from autopilot.battery import Battery
from autopilot.cascade import CascadeTarget, Table3Cascade
from autopilot.commander import Commander, DemandKind
from autopilot.commands import CommandHandler, Instant, LockstepControl
from autopilot.estimator import estimate_row, make_estimator
from autopilot.failsafes import Failsafes
from autopilot.links import Ids, Link
from autopilot.lockstep import CLIENT_FINISHED, LOCKSTEP_COUNTS, SAMPLE_RESEND_S, LockstepClient
from autopilot.mission import MissionRunner
from autopilot.mission_transfer import MissionTransfer
from autopilot.mixer import ThrustTorqueAllocator
from autopilot.params import ParamProtocol, ParamStore
from autopilot.setpoints import SetpointRejected, decode_actuator_target, decode_position_target
from autopilot.signing import SigningControl
from autopilot.simulator_watch import SimulatorWatch
from autopilot.snapshot import VehicleSnapshot
from autopilot.telemetry import OnDemand, Telemetry, heartbeat, odometry_message
from quadpath_interfaces.airframe import Airframe
from quadpath_interfaces.bus import autopilot_status_key
from quadpath_interfaces.codec import messages as F
from quadpath_interfaces.estimate_log import EstimateLogWriter
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import (
    CMD_LOCKSTEP_CLIENT,
    COMP_SIMULATOR,
    HIL_FLAG_LOCKSTEP,
    HIL_FLAG_RUN_OVER,
    SocketWaiter,
    UdpEndpoint,
    mavlink,
)
from quadpath_interfaces.signing import SigningKey
from quadpath_interfaces.tick_costs import TickCosts

log = logging.getLogger(__name__)
M = mavlink

HIL_PERIOD_US = 4000  # nominal; the real step is read from consecutive HIL_SENSOR times
FORWARD_PER_S = 20  # STATUSTEXTs forwarded between links per wall second
STALLED_HEARTBEAT_S = 1.0  # wall seconds without a tick before heartbeats go out on wall time
#: Datagrams read per link between two looks at the simulator: a flood on a link delays the next
#: control tick by at most this many messages (the kernel drops what does not fit its buffer).
LINK_DATAGRAMS_PER_PASS = 8
#: a step's HIL messages that wait for its HIL_SENSOR (the set's last): applied with it, or dropped with it
HELD_WITH_THE_SET = ("ODOMETRY", "HIL_GPS", "HIL_STATE_QUATERNION")
#: what the loop's wall time is spent on: waiting for the simulator's sensors and for the lockstep
#: client's answer, reading, the control law, the lockstep sample, the actuator message, telemetry
#: and everything slow (status, mission protocol, wall-clock heartbeats)
ACTIVITIES = ("wait_simulator", "wait_guidance", "receive", "control", "sample", "actuators", "telemetry", "status")


class FlightController:
    def __init__(self, airframe: Airframe, params: ParamStore, home: Home, hil: UdpEndpoint, links: list[Link],
                 system_id: int = 1, lockstep_wait_s: float = 0.0, lockstep_timeout_s: float = 2.0,
                 ground_truth_hz: float = 10.0, session=None, vehicle: str = "quad", spin_s: float = 0.0,
                 signing_key: SigningKey | None = None, signing_key_file: Path | None = None,
                 realtime_sim: bool = False, battery_charge: float = 1.0, estimate_log: Path | None = None,
                 end_with_client: bool = False):
        self.airframe = airframe
        self.params = params
        self.home = home
        self.hil = hil
        self.links = links
        self.ids = Ids(system_id, M.MAV_COMP_ID_AUTOPILOT1)
        self.lockstep_wait_s = lockstep_wait_s
        self.end_with_client = end_with_client  # a lockstep client that leaves ends the run (HIL_FLAG_RUN_OVER)
        self.run_over = False
        self.lockstep_timeout_s = lockstep_timeout_s
        self.ground_truth_hz = ground_truth_hz
        self.costs = TickCosts(ACTIVITIES)  # wall time per activity of the loop, for quadpath bench
        self.waiter = SocketWaiter(spin_s)  # the next HIL or lockstep message: poll before sleeping
        self.estimator = make_estimator(params, home, airframe.gravity)  # QP_EST, at boot
        self.estimate_log = EstimateLogWriter(estimate_log) if estimate_log is not None else None
        self.estimate = None
        self.commander = Commander(params, self.notify)
        self.sim_watch = SimulatorWatch(params, self.notify, realtime_sim)
        self.commander.sensors_ok = lambda: self.sim_watch.sensors_ok
        self.cascade = Table3Cascade(params, airframe)
        self.allocator = ThrustTorqueAllocator(airframe)
        self.battery = Battery(initial_charge=battery_charge, min_charge=params["SIM_BAT_MIN_PCT"] / 100.0)
        self.failsafes = Failsafes(params, self.battery)
        self.failsafes.navigation.source = lambda: self.estimator.status
        self.commander.failsafes = self.failsafes
        self.mission = MissionRunner(params, home, self._item_reached)
        self.commander.mission = self.mission
        self.telemetry = Telemetry(system_id)
        self.on_demand = OnDemand(self.telemetry, self.snapshot)
        self.commands = CommandHandler(self.ids, self.commander, self.mission, home, self._now, self.notify,
                                       self.on_demand, LockstepControl(self.register_lockstep_client,
                                                                       self.unregister_lockstep_client))
        self.param_protocol = ParamProtocol(params, *self.ids, lambda text: self.notify(M.MAV_SEVERITY_WARNING, text))
        self.mission_transfer = MissionTransfer(self.mission, self.notify, self.ids,
                                                lambda: self.on_demand.build(M.MAVLINK_MSG_ID_MISSION_CURRENT))
        self.lockstep: LockstepClient | None = None
        self._lockstep_link: Link | None = None
        self._lockstep_counts = dict.fromkeys(LOCKSTEP_COUNTS, 0)  # of the clients that left
        self.time_us = 0
        self.last_tick_us: int | None = None
        self.pending_tick = None
        self._sensor_set: list = []  # this step's HELD_WITH_THE_SET messages, until its HIL_SENSOR says it is new
        self.duplicate_sensor_sets = 0
        self.motor_percent = [0.0, 0.0, 0.0, 0.0]
        self.cascade_target: CascadeTarget | None = None
        self.load_percent = 0.0
        self.stop = False
        self._started_wall = time.perf_counter()
        self._last_tick_wall = time.perf_counter()
        self._last_wall_heartbeat = 0.0
        self._forward_window, self._forwarded = 0.0, 0
        self._last_actuators = None
        self._rejected_setpoints = 0
        self._said = set()
        self._status_pub = session.declare_publisher(autopilot_status_key(vehicle)) if session is not None else None
        self._status_every_us = 100_000
        self._next_status_us = 0
        params.on_change(self._param_changed)
        self.signing = SigningControl(links, signing_key, signing_key_file, self.notify,
                                      lambda: self.commander.armed, self._for_us)

    # --- small services -------------------------------------------------------------------------
    @property
    def t(self) -> float:
        return self.time_us * 1e-6

    def notify(self, severity: int, text: str) -> None:
        """A STATUSTEXT on every link (and the log): events a pilot must see."""
        log.log(logging.WARNING if severity <= M.MAV_SEVERITY_WARNING else logging.INFO, "%s", text)
        msg = M.MAVLink_statustext_message(severity, text[:50].encode())
        for link in self.links:
            link.endpoint.send(msg)

    def notify_once(self, key: str, severity: int, text: str) -> None:
        if key not in self._said:
            self._said.add(key)
            self.notify(severity, text)

    def _now(self) -> Instant:
        return Instant(self.time_us, self.estimate)

    def snapshot(self) -> VehicleSnapshot:
        """The vehicle now, for telemetry."""
        return VehicleSnapshot(self.time_us, self.estimate, self.commander.view(), tuple(self.motor_percent),
                               self.cascade_target, self.cascade.last,
                               self.battery.reading(self.failsafes.battery.level.charge_state),
                               self.mission.view(), self.home, self.load_percent, self.sim_watch.sensors_ok,
                               self.estimator.status)

    def _item_reached(self, seq: int) -> None:
        for link in self.links:
            link.endpoint.send(M.MAVLink_mission_item_reached_message(seq))

    def _param_changed(self, name: str, value: float) -> None:
        if name == "QP_LINK_LAT_MS" and self.lockstep is not None:
            self.lockstep.latency_us = round(value * 1000)
        elif name == "SIM_BAT_MIN_PCT":
            self.battery.min_charge = value / 100.0

    # --- lockstep client ------------------------------------------------------------------------
    def register_lockstep_client(self, link: Link, addr: tuple[str, int], interval_us: int) -> int:
        """(Re-)register the client at ``addr``; between runs of a campaign this changes the sample interval."""
        if self.lockstep is not None:
            self.unregister_lockstep_client("registering again")
        self.lockstep = LockstepClient(addr, M.MAVLINK_MSG_ID_ODOMETRY, interval_us,
                                       round(self.params["QP_LINK_LAT_MS"] * 1000))
        self._lockstep_link = link
        # the first sample at the very next tick: a campaign run starts where the vehicle was reset
        start = self.time_us if self.last_tick_us is None else self.last_tick_us + 1
        link.set_interval(M.MAVLINK_MSG_ID_ODOMETRY, interval_us, start)
        log.info("lockstep client %s:%d registered on %s (ODOMETRY every %d µs)", *addr, link.name, interval_us)
        return M.MAV_RESULT_ACCEPTED

    def lockstep_counts(self) -> dict:
        """Answers, misses, samples sent again and duplicate answers dropped, over every client of the run
        (the one still registered included)."""
        client = self.lockstep
        return {key: n + (getattr(client, key) if client is not None else 0)
                for key, n in self._lockstep_counts.items()}

    def unregister_lockstep_client(self, reason: str) -> None:
        client = self.lockstep
        if client is None:
            return
        self.lockstep, link = None, self._lockstep_link
        self._lockstep_link = None
        log.info("lockstep client left (%s): %d answers, %d misses", reason, client.answered, client.misses)
        for key in LOCKSTEP_COUNTS:
            self._lockstep_counts[key] += getattr(client, key)
        for msg in client.drain():
            self._handle(link, msg, client.address)
        if self.end_with_client and reason == CLIENT_FINISHED and not self.run_over:
            self.run_over = True  # from this tick on the actuator messages ask the simulator to end the run
            log.info("the lockstep client finished its flight at t=%.3f s: the run ends", self.t)

    def _wait_for_answers(self, tick_us: int) -> None:
        client, link = self.lockstep, self._lockstep_link
        if client is None or not client.waiting_for(tick_us):
            return
        now = time.perf_counter()
        deadline, resend_at = now + self.lockstep_timeout_s, now + SAMPLE_RESEND_S
        sock = link.endpoint.sock
        while self.lockstep is client and client.waiting_for(tick_us):
            now = time.perf_counter()
            if now >= deadline:
                client.misses += 1
                self.notify(M.MAV_SEVERITY_CRITICAL, "Offboard client stopped answering")
                self.unregister_lockstep_client("no answer")
                return
            if now >= resend_at:  # the sample or its answer may have been lost: ask again
                if (sample := client.awaited_sample()) is not None:
                    link.endpoint.send(sample)
                    client.resends += 1
                resend_at = now + SAMPLE_RESEND_S
            ready = self.waiter.wait([sock], min(deadline, resend_at) - now)
            self.costs.mark("wait_guidance")
            if ready:
                for msg, addr in link.endpoint.receive_with_sender():
                    self._route(link, msg, addr)
                self.costs.mark("receive")

    # --- message routing ------------------------------------------------------------------------
    def _route(self, link: Link, msg, addr) -> None:
        client = self.lockstep
        if client is not None and link is self._lockstep_link and addr == client.address \
                and not _is_lockstep_command(msg):
            client.receive(msg)  # applied at the tick it is due
        else:
            self._handle(link, msg, addr)

    def _handle(self, link: Link, msg, addr) -> None:
        kind = msg.get_type()
        try:
            if kind in ("COMMAND_LONG", "COMMAND_INT"):
                self.commands.handle(msg, link, addr)
            elif kind == "SET_POSITION_TARGET_LOCAL_NED":
                if self._for_us(msg):
                    self.commander.offboard_setpoint(decode_position_target(msg), self.t)
            elif kind == "SET_ACTUATOR_CONTROL_TARGET":
                if self._for_us(msg):
                    self.commander.offboard_setpoint(decode_actuator_target(msg, self.airframe), self.t)
            elif kind.startswith("PARAM_"):
                replies = self.param_protocol.handle(msg)
                if replies is not None:
                    for out in self.links:  # a changed value is told to every link
                        out.endpoint.send_all(replies.to_all)
                    link.endpoint.send_all(replies.to_sender)
            elif kind.startswith("MISSION_"):
                self.mission_transfer.handle(link, msg)
            elif kind == "TIMESYNC":
                if msg.tc1 == 0 and self.time_us > 0:  # a request; our clock (simulated ns) once it runs
                    link.endpoint.send(M.MAVLink_timesync_message(self.time_us * 1000, msg.ts1))
            elif kind == "SET_MODE":
                self.commands.handle_set_mode(msg, link, addr)
            elif kind == "STATUSTEXT":
                self._forward(link, msg)
            elif kind == "SETUP_SIGNING":  # never forwarded: a key stays on the link it came by
                self.signing.handle_setup(link, msg)
            elif kind == "HEARTBEAT":
                if msg.type == M.MAV_TYPE_GCS:  # what PX4 counts as a ground station (onboard ones do not)
                    self.failsafes.data_link.gcs_heartbeat(self.t)
        except SetpointRejected as why:
            self._rejected_setpoints += 1
            self.notify_once(f"setpoint:{why}", M.MAV_SEVERITY_WARNING, f"Setpoint refused: {why}")
        except Exception:  # DESIGN §9: nothing from the network may stop the loop
            log.exception("dropped a %s", kind)

    def _for_us(self, msg) -> bool:
        return self.ids.named_in(msg.target_system, msg.target_component)

    def _forward(self, link: Link, msg) -> None:
        """A companion's or ground station's STATUSTEXT reaches the other links unchanged (its own system
        and component), as PX4 forwards between MAVLink instances — so a pilot sees what the guidance
        says.  At most FORWARD_PER_S a wall second: a flood on one link must not be multiplied."""
        now = time.perf_counter()
        if now - self._forward_window >= 1.0:
            self._forward_window, self._forwarded = now, 0
        if self._forwarded >= FORWARD_PER_S:
            return
        self._forwarded += 1
        frame = bytes(msg.get_msgbuf())
        for other in self.links:
            if other is not link:
                other.endpoint.write(frame)

    # --- HIL ------------------------------------------------------------------------------------
    def _on_hil(self, msg) -> None:
        """A step's sensor set ends with its HIL_SENSOR (sitl.sensors).  The simulator sends a set again
        when our answer is late or lost, and a copy may arrive after its tick: its HIL_GPS must not
        reach the estimator a second time (an EKF would fuse the fix twice, at the next tick).  So
        the set's other messages wait for its HIL_SENSOR, and go with it or are dropped with it."""
        kind = msg.get_type()
        if kind in HELD_WITH_THE_SET:
            self._sensor_set.append(msg)
        elif kind == "HIL_SENSOR":
            self.sim_watch.heard(time.perf_counter())
            held, self._sensor_set = self._sensor_set, []
            if self.last_tick_us is not None and msg.time_usec <= self.last_tick_us:
                self.duplicate_sensor_sets += 1
                if msg.time_usec == self.last_tick_us and self._last_actuators is not None:
                    self.hil.send(self._last_actuators)  # the simulator missed our answer
                return
            estimator = self.estimator
            for m in held:
                kind = m.get_type()
                if kind == "ODOMETRY":
                    estimator.on_odometry(m)
                elif kind == "HIL_GPS":
                    estimator.on_gps(m)
                else:
                    estimator.on_ground_truth(m)
            estimator.on_hil_sensor(msg)
            self.pending_tick = msg

    def _ready_for_tick(self) -> bool:
        if self.pending_tick is None:
            return False
        if self.last_tick_us is None and self.lockstep is None and self.lockstep_wait_s > 0:
            return time.perf_counter() - self._started_wall >= self.lockstep_wait_s  # hold t = 0 for a client
        return True

    def tick(self) -> None:
        """One control tick.  Only what the next physics step needs happens before the actuator
        message; telemetry and bookkeeping follow it, while the simulator steps (two cores overlap)."""
        costs = self.costs
        if self.last_tick_us is None:
            costs.restart()  # the run starts at the first tick
        sensor, self.pending_tick = self.pending_tick, None
        t_us = sensor.time_usec
        dt = (t_us - self.last_tick_us) * 1e-6 if self.last_tick_us is not None else HIL_PERIOD_US * 1e-6
        self.time_us = t_us
        t = self.t
        self.estimate = self.estimator.update(t)
        client, link = self.lockstep, self._lockstep_link
        # only the lockstep link's schedule is needed before the actuators (its sample); the other
        # links' are read after them: nothing before the actuators touches their streams
        sample_link = link if client is not None else None
        sample_due = sample_link.due(t_us) if sample_link is not None else []
        costs.mark("control")
        if client is not None:
            self._send_lockstep_sample(t_us, [(sample_link, sample_due)])
            costs.mark("sample")
            self._wait_for_answers(t_us)
            client, link = self.lockstep, self._lockstep_link
            if client is not None:
                for msg in client.due_batches(t_us):  # may unregister the client: keep our references
                    self._handle(link, msg, client.address)
        demand = self.commander.update(t, self.estimate, dt)
        if self.commander.reset_controllers:
            self.cascade.reset()
            self.commander.reset_controllers = False
        self.motor_percent = self._motors(demand, dt)
        controls = [m / 100.0 for m in self.motor_percent] + [0.0] * 12
        mode_flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if self.commander.armed else 0)
        hil_flags = HIL_FLAG_LOCKSTEP | (HIL_FLAG_RUN_OVER if self.run_over else 0)
        self._last_actuators = F.MAVLink_hil_actuator_controls_message(t_us, controls, mode_flags, hil_flags)
        costs.mark("control")
        self.hil.send(self._last_actuators)
        costs.mark("actuators")
        # --- off the critical path ---
        due = [(ln, sample_due if ln is sample_link else ln.due(t_us)) for ln in self.links]
        self.last_tick_us = t_us
        self._last_tick_wall = time.perf_counter()
        status_due = self._status_pub is not None and t_us >= self._next_status_us
        view = None
        if status_due or any(ids for _, ids in due):
            view = self.snapshot()  # what this tick's telemetry tells, built once (and only if asked for)
            self._send_telemetry(due, view)
        costs.mark("telemetry")
        self.battery.update(self.motor_percent, dt)
        if self.estimate_log is not None and self.estimate is not None:
            self.estimate_log.append(estimate_row(self.estimate))
        if status_due:
            self._next_status_us = t_us + self._status_every_us
            self._publish_status(view)
        costs.mark("status")
        costs.tick()

    def _send_lockstep_sample(self, t_us: int, due) -> None:
        """The client's sample goes out before the answer is awaited; the rest of the tick's telemetry
        follows the actuator message.  Either way the order on the link is fixed, so the client's
        view at each sample is the same on every run."""
        for link, ids in due:
            if link is self._lockstep_link and M.MAVLINK_MSG_ID_ODOMETRY in ids and self.estimate is not None:
                ids.remove(M.MAVLINK_MSG_ID_ODOMETRY)
                sample = odometry_message(t_us, self.estimate)
                link.endpoint.send(sample)
                self.lockstep.sample_sent(t_us, sample)

    def _motors(self, demand, dt: float) -> list[float]:
        if demand.kind == DemandKind.OFF:
            self.cascade_target = None
            return [0.0, 0.0, 0.0, 0.0]
        if demand.kind == DemandKind.IDLE:
            self.cascade_target = None
            self.cascade.reset()
            return [self.params["QP_IDLE_THR"]] * 4
        if demand.kind == DemandKind.THRUST_TORQUE:
            self.cascade_target = None
            return self.allocator.percent(*demand.target)
        self.cascade_target = demand.target
        return self.cascade.update(self.estimate, demand.target, dt)

    def _send_telemetry(self, due, view: VehicleSnapshot) -> None:
        build = self.telemetry.build
        for link, ids in due:
            if ids:
                link.endpoint.send_all([m for m in (build(i, view) for i in ids) if m is not None])

    def _publish_status(self, view: VehicleSnapshot) -> None:
        c = view.commander
        status = {"t": view.time_us * 1e-6, "mode": c.mode.label, "armed": c.armed,
                  "landed_state": c.landed_state.name, "failsafe": c.failsafe,
                  "motor_percent": list(view.motor_percent),
                  "target": _target_status(view.cascade_target),
                  "lockstep": None if self.lockstep is None else
                  {"answered": self.lockstep.answered, "misses": self.lockstep.misses},
                  "rejected_setpoints": self._rejected_setpoints}
        self._status_pub.put(json.dumps(status))

    # --- the loop -------------------------------------------------------------------------------
    def _heartbeat_to_sim(self) -> None:
        self.hil.send(heartbeat(self.commander))

    def run(self) -> None:
        self._heartbeat_to_sim()
        if (interval := self._ground_truth_interval_us()) is not None:
            self.hil.send(M.MAVLink_command_long_message(1, COMP_SIMULATOR, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                         M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, interval,
                                                         0, 0, 0, 0, 0))
        socks = [self.hil.sock] + [link.endpoint.sock for link in self.links]
        costs = self.costs
        by_sock = {link.endpoint.sock: link for link in self.links}
        while not self.stop:
            timeout = 0.0 if self._ready_for_tick() else 0.1
            readable = self.waiter.wait(socks, timeout)
            costs.mark("wait_simulator")
            for sock in readable:
                if sock is self.hil.sock:
                    for msg in self.hil.receive():
                        self._on_hil(msg)
                else:
                    link = by_sock[sock]
                    for msg, addr in link.endpoint.receive_with_sender(LINK_DATAGRAMS_PER_PASS):
                        self._route(link, msg, addr)
            costs.mark("receive")
            if self._ready_for_tick():
                self.tick()
            self.mission_transfer.poll()
            self._watch_simulator()
            costs.mark("status")

    def _ground_truth_interval_us(self) -> float | None:
        """The HIL_STATE_QUATERNION interval to ask the simulator for (-1: none), None: its default."""
        if self.estimator.accel_from_truth:
            return HIL_PERIOD_US  # the estimate's D signal: every step
        if self.ground_truth_hz < 0:
            return None
        return -1 if self.ground_truth_hz == 0 else 1e6 / self.ground_truth_hz

    def _watch_simulator(self) -> None:
        """While simulated time stands still, heartbeats (and SYS_STATUS where it streams) keep the
        links alive on wall time; a lost simulator is told at once."""
        now = time.perf_counter()
        if self.sim_watch.poll(now, self.pending_tick is not None, self._last_tick_wall):
            self._send_wall_status()
            self._last_wall_heartbeat = now
        if now - self._last_tick_wall < STALLED_HEARTBEAT_S or now - self._last_wall_heartbeat < 1.0:
            return
        self._last_wall_heartbeat = now
        self._send_wall_status()

    def _send_wall_status(self) -> None:
        hb = heartbeat(self.commander, self.sim_watch.sensors_ok)
        status = self.on_demand.build(M.MAVLINK_MSG_ID_SYS_STATUS)
        for link in self.links:
            link.endpoint.send(hb)
            if link.interval_us(M.MAVLINK_MSG_ID_SYS_STATUS) > 0:
                link.endpoint.send(status)
        self.hil.send(hb)


def _is_lockstep_command(msg) -> bool:
    """Registration is protocol, not flight: it is handled on arrival, never held in a batch."""
    return msg.get_type() == "COMMAND_LONG" and msg.command == CMD_LOCKSTEP_CLIENT


def _target_status(target: CascadeTarget | None) -> dict | None:
    """The cascade target in the status JSON: enum members as their words."""
    if target is None:
        return None
    return {**target._asdict(), "horizontal": target.horizontal.value}
