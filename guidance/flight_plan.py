"""A path-following flight, phase by phase, driven by the telemetry samples.

    prepare (MIS_TAKEOFF_ALT) -> arm -> take off -> settle at the path start -> OFFBOARD
    -> follow the path for N laps -> land -> disarm -> done

or, from a hover at the path start (``start="hover"``: the simulator placed the vehicle there, airborne,
motors at hover speed, as the paper's §5 simulations begin):

    arm (forced: PX4 refuses to arm in the air otherwise) -> OFFBOARD -> follow ... -> done

The forced arm rides in the answer to the very first sample with the hold setpoint that closes it, so
the autopilot holds the vehicle from its first control tick and OFFBOARD finds its setpoints streaming.
With ``finish="hover"`` the flight is done at the sample that completes the laps: its answer (the
follower's own setpoint) leaves lockstep saying so, and an autopilot started with ``--end-with-client``
then asks the simulator to end the run at that tick (quadpath_interfaces.mavlink.HIL_FLAG_RUN_OVER):
no landing, and the run still ends at a determined simulated instant.

Every decision is taken at a sample, from the sample and what the autopilot said before it, and every
command rides in the answer to a sample: so in lockstep the whole flight happens at the same simulated
instants on every run.  Commands are re-sent after ``RESEND_S`` simulated seconds without an ACK.
Between take-off and the path the vehicle holds the path start (proof-of-life setpoints, as PX4 wants
before OFFBOARD); the follower takes over at the first sample after the mode switch is acknowledged.

If the follower fails the flight (``FollowerFault``: it raised, returned garbage, or its reset was
refused) the guidance says why (STATUSTEXT, log, the record's ``failure``), answers one last time with
a hold where the vehicle is, leaves lockstep and stops streaming setpoints: the autopilot's offboard-
loss failsafe then holds and lands the vehicle (COM_OF_LOSS_T, QP_OFB_HOLD_T), as it would for a dead
companion computer.  The flight ends, failed, once the vehicle is down and disarmed.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from enum import Enum
from typing import NamedTuple

from guidance.follow_step import FollowerFault, FollowStep
from guidance.followers.base import Follower
from guidance.offboard import OffboardLink
from quadpath_interfaces.flight_record import ComputeSummary, FlightRecord
from quadpath_interfaces.mavlink import FORCE_ARM_MAGIC, mavlink
from quadpath_interfaces.px4 import MainMode
from quadpath_interfaces.records import PositionYaw, VehicleState

log = logging.getLogger(__name__)
M = mavlink

RESEND_S = 0.5
MAX_TRIES = 6
NAN = float("nan")
LAND_COMMAND = (M.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN)

START_GROUND, START_HOVER = "ground", "hover"
#: where a flight begins: on the ground below the path start, or hovering at it
STARTS = (START_GROUND, START_HOVER)
FINISH_LAND, FINISH_HOVER = "land", "hover"
#: how it ends after the laps: land and disarm, or just there, hovering (the run ends with the flight)
FINISHES = (FINISH_LAND, FINISH_HOVER)


class Phase(Enum):
    PREPARE = "prepare"
    ARM = "arm"
    TAKEOFF = "takeoff"
    SETTLE = "settle"
    OFFBOARD = "offboard"
    FOLLOW = "follow"
    LAND = "land"
    DISARM = "disarm"
    FAILSAFE = "failsafe"  # the follower failed; the autopilot's failsafe brings the vehicle down
    DONE = "done"
    FAILED = "failed"


#: phases entered during a sample that act on that same sample (the others start at the next one)
IMMEDIATE = (Phase.FOLLOW, Phase.LAND, Phase.DISARM)


class Answer(NamedTuple):
    """What answers one sample: messages, then the setpoint that closes the batch (None: no answer at
    all); ``last`` carries the lockstep unregistration with it, ``run_over`` says in it that the
    flight is over and the run may end (a hover finish)."""

    messages: list
    setpoint: object | None
    last: bool = False
    run_over: bool = False


def reaches_time_limit(t: float, interval_s: float, limit_s: float) -> bool:
    """Whether the sample after one at ``t`` would fall at or past ``limit_s``.  A simulator given
    that limit stops once its time reaches it (sitl.hil_link), so it never sends that sample: the
    flight ends with this one's answer instead of waiting for telemetry that never comes."""
    return t + interval_s >= limit_s - 1e-9


@dataclass
class Tolerances:
    settle_distance_m: float = 0.05
    settle_speed_mps: float = 0.05
    settle_time_s: float = 1.0
    settle_timeout_s: float = 90.0
    phase_timeout_s: float = 60.0
    arm_wait_s: float = 30.0  # simulated s a refused arming is asked again (the autopilot's EKF may converge)
    land_timeout_s: float = 120.0


@dataclass
class FlightLog:
    """What the flight itself notes (the follow step keeps compute times and laps)."""

    events: dict = field(default_factory=dict)  # phase -> simulated time it began
    samples: int = 0
    failure: str | None = None


class CommandSender:
    """One command at a time, re-sent on simulated time until its ACK comes (or MAX_TRIES)."""

    def __init__(self, link: OffboardLink):
        self.link = link
        self._command: tuple[int, object] | None = None
        self._sent_t = -math.inf
        self._tries = 0

    @property
    def pending(self) -> bool:
        return self._command is not None

    def issue(self, command: int, *params: float) -> None:
        self.link.status.acks.pop(command, None)
        self._command = (command, self.link.command_message(command, *params))
        self._sent_t, self._tries = -math.inf, 0

    def result(self, t: float, out: list) -> int | None:
        """The ACK result of the pending command, or None (re-sending it into ``out`` when due)."""
        if self._command is None:
            return None
        command, msg = self._command
        result = self.link.status.acks.get(command)
        if result is not None and self._tries > 0:
            self._command = None
            return result
        if t - self._sent_t >= RESEND_S:
            if self._tries >= MAX_TRIES:
                self._command = None
                return M.MAV_RESULT_FAILED
            out.append(msg)
            self._sent_t, self._tries = t, self._tries + 1
        return None


class PathFlight:
    def __init__(self, link: OffboardLink, follower: Follower, laps: float, tolerances: Tolerances | None = None,
                 watchdog=None, start: str = START_GROUND, finish: str = FINISH_LAND):
        if start not in STARTS:
            raise ValueError(f"a flight starts from one of {', '.join(STARTS)}, not {start!r}")
        if finish not in FINISHES:
            raise ValueError(f"a flight finishes with one of {', '.join(FINISHES)}, not {finish!r}")
        self.link = link
        self.start_from = start
        self.finish_with = finish
        self.follower = follower
        self.path = follower.path
        self.tol = tolerances or Tolerances()
        self.laps = laps
        self.lap_gamma = self.path.lap_gamma
        self.stop_gamma = self.path.gamma_start + laps * self.lap_gamma
        start = self.path.point(self.path.gamma_start)
        self.start = PositionYaw(*start, self.path.heading(self.path.gamma_start))
        self.phase = Phase.PREPARE
        self.log = FlightLog()
        self.follow = FollowStep(follower, self.lap_gamma, watchdog)
        self.commands = CommandSender(link)
        self._phase_t = 0.0
        self._param_sent_t = -math.inf
        self._settled_since: float | None = None
        self._arm_again_t = math.inf
        self._hold: PositionYaw | None = None
        self._handlers = {Phase.PREPARE: self._prepare, Phase.ARM: self._arm, Phase.TAKEOFF: self._takeoff,
                          Phase.SETTLE: self._settle, Phase.OFFBOARD: self._offboard, Phase.FOLLOW: self._follow,
                          Phase.LAND: self._land, Phase.DISARM: self._disarm, Phase.FAILSAFE: self._failsafe,
                          Phase.DONE: self._hold_here, Phase.FAILED: self._hold_here}

    @property
    def finished(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAILED)

    @property
    def failure(self) -> str | None:
        return self.log.failure

    # --- one sample -----------------------------------------------------------------------------
    def step(self, state: VehicleState) -> Answer:
        """The answer to this sample."""
        self.log.samples += 1
        if not self.log.events:
            self._enter(Phase.PREPARE, state.t)
        out: list = []
        phase = self.phase
        answer = self._handlers[phase](state, out)
        while answer is None and self.phase != phase and self.phase in IMMEDIATE:
            phase = self.phase
            answer = self._handlers[phase](state, out)
        if answer is None:
            answer = Answer(out, self._hold_setpoint(state))
        if self.finished and not answer.last:  # the flight's last answer leaves lockstep
            answer = Answer(answer.messages, answer.setpoint, True)
        return answer

    def within_time_limit(self, state: VehicleState, answer: Answer, interval_s: float, limit_s: float) -> Answer:
        """``answer`` as it stands, or, at the last sample before a simulated-time limit the simulator
        shares (``reaches_time_limit``), the flight failed on it and the answer leaving lockstep."""
        if self.finished or not reaches_time_limit(state.t, interval_s, limit_s):
            return answer
        self.fail(state.t, f"simulated time limit {limit_s} s")
        return Answer(answer.messages, answer.setpoint, last=True)

    def fail(self, t: float, why: str) -> None:
        """End the flight as failed (before the follower took over, or by the launcher's limits)."""
        log.error("flight failed in %s: %s", self.phase.value, why)
        self.log.failure = f"{self.phase.value}: {why}"
        self._enter(Phase.FAILED, t)

    # --- phases (each returns the Answer, or None for "hold, and go on to an immediate phase") -----
    def _prepare(self, state: VehicleState, out: list) -> Answer | None:
        t = state.t
        if self.start_from == START_HOVER:  # nothing to take off to: take the vehicle over where it hovers
            self._enter(Phase.ARM, t)
            self.commands.issue(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM_MAGIC)
            self.commands.result(t, out)
            return None
        value = self.link.status.params.get("MIS_TAKEOFF_ALT")
        if value is not None and abs(value - self.start.z) < 1e-3:
            self._enter(Phase.ARM, t)
            self.commands.issue(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        elif t - self._param_sent_t >= RESEND_S:
            out.append(self.link.param_set_message("MIS_TAKEOFF_ALT", self.start.z))
            self._param_sent_t = t
        elif t - self._phase_t > self.tol.phase_timeout_s:
            self.fail(t, "MIS_TAKEOFF_ALT not set")
        return None

    def _arm(self, state: VehicleState, out: list) -> Answer | None:
        t = state.t
        result = self.commands.result(t, out)
        if result == M.MAV_RESULT_ACCEPTED and self.start_from == START_HOVER:
            self._enter_offboard(t)
            self.commands.result(t, out)  # in this answer: the vehicle is already where the path starts
        elif result == M.MAV_RESULT_ACCEPTED:
            self._enter(Phase.TAKEOFF, t)
            self.commands.issue(M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
        elif result == M.MAV_RESULT_DENIED and t - self._phase_t < self.tol.arm_wait_s:
            self._arm_again_t = t + RESEND_S  # a pre-arm check not passed yet (an EKF converging): ask again
        elif result is not None:
            self.fail(t, f"arming refused ({result})")
        elif not self.commands.pending and t >= self._arm_again_t:
            self.commands.issue(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        return None

    def _takeoff(self, state: VehicleState, out: list) -> Answer | None:
        result = self.commands.result(state.t, out)
        if result == M.MAV_RESULT_ACCEPTED:
            self._enter(Phase.SETTLE, state.t)
        elif result is not None:
            self.fail(state.t, f"take-off refused ({result})")
        return None

    def _settle(self, state: VehicleState, out: list) -> Answer | None:
        t, tol = state.t, self.tol
        near = math.dist(state.position, self.start[:3]) < tol.settle_distance_m
        if near and state.speed() < tol.settle_speed_mps:
            self._settled_since = t if self._settled_since is None else self._settled_since
            if t - self._settled_since >= tol.settle_time_s:
                self._enter_offboard(t)
                return None
        else:
            self._settled_since = None
        if t - self._phase_t > tol.settle_timeout_s:
            self.fail(t, "did not settle at the path start")
        return None

    def _offboard(self, state: VehicleState, out: list) -> Answer | None:
        result = self.commands.result(state.t, out)
        if result == M.MAV_RESULT_ACCEPTED:
            self._enter(Phase.FOLLOW, state.t)
            try:
                self.follow.reset(state)
            except FollowerFault as fault:
                return self._give_up(state, out, str(fault))
        elif result is not None:
            self.fail(state.t, f"OFFBOARD refused ({result})")
        return None

    def _follow(self, state: VehicleState, out: list) -> Answer | None:
        try:
            setpoint = self.follow(state)
        except FollowerFault as fault:
            return self._give_up(state, out, str(fault))
        if self.follower.gamma < self.stop_gamma:
            return Answer(out, setpoint)
        self._hold = PositionYaw(state.x, state.y, state.z, state.psi)  # where the laps ended
        if self.finish_with == FINISH_HOVER:
            self._enter(Phase.DONE, state.t)
            return Answer(out, setpoint, last=True, run_over=True)  # the follower's command to the last
        self._enter(Phase.LAND, state.t)
        self.commands.issue(*LAND_COMMAND)
        self.commands.result(state.t, out)
        return Answer(out, setpoint)

    def _land(self, state: VehicleState, out: list) -> Answer | None:
        result = self.commands.result(state.t, out)
        if result is not None and result != M.MAV_RESULT_ACCEPTED:
            self.commands.issue(*LAND_COMMAND)
        if self.link.status.landed_state == M.MAV_LANDED_STATE_ON_GROUND and not self.commands.pending:
            self._enter(Phase.DISARM, state.t)
            self.commands.issue(M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        elif state.t - self._phase_t > self.tol.land_timeout_s:
            self.fail(state.t, "did not land")
        return None

    def _disarm(self, state: VehicleState, out: list) -> Answer | None:
        result = self.commands.result(state.t, out)
        if result == M.MAV_RESULT_ACCEPTED:
            self._enter(Phase.DONE, state.t)
        elif result is not None:
            self.fail(state.t, f"disarm refused ({result})")
        return None

    def _failsafe(self, state: VehicleState, out: list) -> Answer:
        """Not answering any more: watch the autopilot's failsafe put the vehicle down."""
        st = self.link.status
        if not st.armed and st.landed_state == M.MAV_LANDED_STATE_ON_GROUND:
            self._enter(Phase.FAILED, state.t)
        elif state.t - self._phase_t > self.tol.land_timeout_s:
            log.error("the vehicle did not come down within %g s of the failsafe", self.tol.land_timeout_s)
            self._enter(Phase.FAILED, state.t)
        return Answer([], None)

    def _hold_here(self, state: VehicleState, out: list) -> Answer | None:
        return None

    # --- helpers --------------------------------------------------------------------------------
    def _enter_offboard(self, t: float) -> None:
        self._enter(Phase.OFFBOARD, t)
        armed_flag = M.MAV_MODE_FLAG_SAFETY_ARMED if self.link.status.armed else 0
        self.commands.issue(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | armed_flag,
                            MainMode.OFFBOARD, 0)

    def _enter(self, phase: Phase, t: float) -> None:
        log.info("t=%7.3f s  %s", t, phase.value)
        self.phase = phase
        self._phase_t = t
        self.log.events.setdefault(phase.value, t)

    def _give_up(self, state: VehicleState, out: list, why: str) -> Answer:
        """The follower failed: say so, hold here in the last answer, leave lockstep (module doc)."""
        log.error("follower fault at t=%.3f s: %s", state.t, why)
        self.log.failure = f"{self.phase.value}: {why}"
        out.extend(self.link.statustext_messages(M.MAV_SEVERITY_CRITICAL, f"Guidance: {why}"))
        self._hold = PositionYaw(state.x, state.y, state.z, state.psi)
        self._enter(Phase.FAILSAFE, state.t)
        return Answer(out, self._hold, last=True)

    def _hold_setpoint(self, state: VehicleState) -> PositionYaw:
        if self.phase in (Phase.LAND, Phase.DISARM, Phase.DONE, Phase.FAILED, Phase.FAILSAFE):
            if self._hold is None:
                self._hold = PositionYaw(state.x, state.y, state.z, state.psi)
            return self._hold
        return self.start


class AirborneRun:
    """One run of a campaign: the simulator has just put the vehicle somewhere in the air; take it
    over at the first sample and follow the path for ``duration_s`` simulated seconds.

    The autopilot is re-initialised through MAVLink in the first answer: disarm and arm again (forced,
    in the air), which resets its integrators, and OFFBOARD; the follower's first setpoint closes the
    same batch, so everything takes effect at the run's first control tick.  A follower fault ends the
    run with a hold where the vehicle is (the campaign resets it for the next run)."""

    REINIT = (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE)

    def __init__(self, link: OffboardLink, follower: Follower, duration_s: float, watchdog=None):
        self.link = link
        self.follower = follower
        self.path = follower.path
        self.duration = duration_s
        self.laps = None
        self.lap_gamma = self.path.lap_gamma
        self.log = FlightLog()
        self.follow = FollowStep(follower, self.lap_gamma, watchdog)
        self.t0: float | None = None
        self.phase = Phase.PREPARE
        self._hold: PositionYaw | None = None

    @property
    def finished(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAILED)

    def step(self, state: VehicleState) -> Answer:
        self.log.samples += 1
        t = state.t
        out: list = []
        if self.t0 is None:
            return self._take_over(state, out)
        if self.phase == Phase.FOLLOW and t - self.t0 > 1.0:
            refused = [c for c in self.REINIT if self.link.status.acks.get(c) != M.MAV_RESULT_ACCEPTED]
            if refused:
                return self._fail(state, out, f"re-initialisation not acknowledged: commands {refused}")
        if self.phase != Phase.FOLLOW:
            return Answer(out, self._hold_setpoint(state))
        if t - self.t0 >= self.duration - 1e-9:
            self.log.events["done"] = t
            self.phase = Phase.DONE
            return Answer(out, self._hold_setpoint(state))
        return self._follow(state, out)

    def _take_over(self, state: VehicleState, out: list) -> Answer:
        t = state.t
        self.t0 = t
        self.log.events["reinit"] = t
        for command in self.REINIT:
            self.link.status.acks.pop(command, None)
        out += [self.link.command_message(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, FORCE_ARM_MAGIC),
                self.link.command_message(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, FORCE_ARM_MAGIC),
                self.link.command_message(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                                          | M.MAV_MODE_FLAG_SAFETY_ARMED, MainMode.OFFBOARD, 0)]
        try:
            self.follow.reset(state)
        except FollowerFault as fault:
            return self._fail(state, out, str(fault))
        self.log.events["follow"] = t
        self.phase = Phase.FOLLOW
        return self._follow(state, out)

    def _follow(self, state: VehicleState, out: list) -> Answer:
        try:
            return Answer(out, self.follow(state))
        except FollowerFault as fault:
            return self._fail(state, out, str(fault))

    def _fail(self, state: VehicleState, out: list, why: str) -> Answer:
        log.error("run failed: %s", why)
        self.log.failure = why
        self.log.events.setdefault("failed", state.t)
        self.phase = Phase.FAILED
        return Answer(out, self._hold_setpoint(state))

    def _hold_setpoint(self, state: VehicleState) -> PositionYaw:
        if self._hold is None:
            self._hold = PositionYaw(state.x, state.y, state.z, state.psi)
        return self._hold


def flight_record(plan: PathFlight | AirborneRun, follower_ref: str, path_ref: str, rate_hz: float,
                  lockstep: bool, tick_costs: dict | None = None) -> FlightRecord:
    """The typed flight record of a flight or a campaign run (quadpath_interfaces.flight_record)."""
    f = plan.follower
    gamma = f.gamma
    return FlightRecord(
        follower=follower_ref, path=path_ref, path_spec=plan.path.spec(), lap_gamma=plan.lap_gamma,
        rate_hz=rate_hz, lockstep=lockstep, phase=plan.phase.value, laps=plan.laps,
        duration_s=getattr(plan, "duration", None), failure=plan.log.failure, params=dict(f.params),
        variants=f.variants(), events=dict(plan.log.events), lap_times=list(plan.follow.lap_times),
        samples=plan.log.samples, compute=ComputeSummary.of_tally(plan.follow.compute),
        gamma_final=gamma if isinstance(gamma, (int, float)) and math.isfinite(gamma) else None,
        follower_output=f.output.value, tick_costs=tick_costs or {})
