"""A path-following flight, phase by phase, driven by the telemetry samples.

    prepare (MIS_TAKEOFF_ALT) -> arm -> take off -> settle at the path start -> OFFBOARD
    -> follow the path for N laps -> land -> disarm -> done

Every decision is taken at a sample, from the sample and what the autopilot said before it, and every
command rides in the answer to a sample: so in lockstep the whole flight happens at the same simulated
instants on every run.  Commands are re-sent after ``RESEND_S`` simulated seconds without an ACK.
Between take-off and the path the vehicle holds the path start (proof-of-life setpoints, as PX4 wants
before OFFBOARD); the follower takes over at the first sample after the mode switch is acknowledged.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from enum import Enum

from guidance.followers.base import Follower, FollowerError
from guidance.offboard import OffboardLink
from quadpath_interfaces.mavlink import mavlink
from quadpath_interfaces.px4 import MainMode
from quadpath_interfaces.records import PositionYaw, VehicleState

log = logging.getLogger(__name__)
M = mavlink

RESEND_S = 0.5
MAX_TRIES = 6
NAN = float("nan")


class Phase(Enum):
    PREPARE = "prepare"
    ARM = "arm"
    TAKEOFF = "takeoff"
    SETTLE = "settle"
    OFFBOARD = "offboard"
    FOLLOW = "follow"
    LAND = "land"
    DISARM = "disarm"
    DONE = "done"
    FAILED = "failed"


@dataclass
class Tolerances:
    settle_distance_m: float = 0.05
    settle_speed_mps: float = 0.05
    settle_time_s: float = 1.0
    settle_timeout_s: float = 90.0
    phase_timeout_s: float = 60.0
    land_timeout_s: float = 120.0


@dataclass
class FlightRecord:
    """What the guidance measured; written as JSON for the metrics."""

    events: dict = field(default_factory=dict)  # phase -> simulated time it began
    lap_times: list = field(default_factory=list)  # simulated time the follower's γ passed each lap
    compute_ns: list = field(default_factory=list)  # follower update cost per call
    samples: int = 0
    failure: str | None = None

    def compute_summary(self) -> dict:
        ns = sorted(self.compute_ns)
        if not ns:
            return {"calls": 0}
        mean = sum(ns) / len(ns)
        return {"calls": len(ns), "mean_us": mean / 1e3, "median_us": ns[len(ns) // 2] / 1e3,
                "p99_us": ns[min(int(len(ns) * 0.99), len(ns) - 1)] / 1e3, "max_us": ns[-1] / 1e3}


class PathFlight:
    def __init__(self, link: OffboardLink, follower: Follower, laps: float, lap_gamma: float,
                 tolerances: Tolerances | None = None):
        self.link = link
        self.follower = follower
        self.path = follower.path
        self.tol = tolerances or Tolerances()
        self.stop_gamma = self.path.gamma_start + laps * lap_gamma
        self.lap_gamma = lap_gamma
        start = self.path.point(self.path.gamma_start)
        self.start = PositionYaw(*start, self.path.heading(self.path.gamma_start))
        self.phase = Phase.PREPARE
        self.record = FlightRecord()
        self._phase_t = 0.0
        self._command: tuple[int, object] | None = None  # (command id, message) awaiting an ACK
        self._sent_t = -math.inf
        self._tries = 0
        self._settled_since: float | None = None
        self._hold: PositionYaw | None = None

    @property
    def finished(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAILED)

    # --- helpers --------------------------------------------------------------------------------
    def _enter(self, phase: Phase, t: float) -> None:
        log.info("t=%7.3f s  %s", t, phase.value)
        self.phase = phase
        self._phase_t = t
        self.record.events.setdefault(phase.value, t)

    def _fail(self, t: float, why: str) -> None:
        log.error("flight failed in %s: %s", self.phase.value, why)
        self.record.failure = f"{self.phase.value}: {why}"
        self._enter(Phase.FAILED, t)

    def _issue(self, t: float, command: int, *params: float) -> None:
        self.link.status.acks.pop(command, None)
        self._command = (command, self.link.command_message(command, *params))
        self._sent_t, self._tries = -math.inf, 0

    def _command_result(self, t: float, out: list) -> int | None:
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

    def _timed_out(self, t: float, limit: float) -> bool:
        return t - self._phase_t > limit

    # --- one sample -----------------------------------------------------------------------------
    def step(self, state: VehicleState):
        """(messages, setpoint) answering this sample."""
        self.record.samples += 1
        t = state.t
        out: list = []
        st = self.link.status
        phase = self.phase
        if phase == Phase.PREPARE:
            if not self.record.events:
                self._enter(Phase.PREPARE, t)
            value = st.params.get("MIS_TAKEOFF_ALT")
            if value is not None and abs(value - self.start.z) < 1e-3:
                self._enter(Phase.ARM, t)
                self._issue(t, M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            elif t - self._sent_t >= RESEND_S:
                out.append(self.link.param_set_message("MIS_TAKEOFF_ALT", self.start.z))
                self._sent_t = t
            elif self._timed_out(t, self.tol.phase_timeout_s):
                self._fail(t, "MIS_TAKEOFF_ALT not set")
        elif phase == Phase.ARM:
            result = self._command_result(t, out)
            if result == M.MAV_RESULT_ACCEPTED:
                self._enter(Phase.TAKEOFF, t)
                self._issue(t, M.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
            elif result is not None:
                self._fail(t, f"arming refused ({result})")
        elif phase == Phase.TAKEOFF:
            result = self._command_result(t, out)
            if result == M.MAV_RESULT_ACCEPTED:
                self._enter(Phase.SETTLE, t)
            elif result is not None:
                self._fail(t, f"take-off refused ({result})")
        elif phase == Phase.SETTLE:
            near = math.dist(state.position, self.start[:3]) < self.tol.settle_distance_m
            if near and state.speed() < self.tol.settle_speed_mps:
                self._settled_since = t if self._settled_since is None else self._settled_since
                if t - self._settled_since >= self.tol.settle_time_s:
                    self._enter(Phase.OFFBOARD, t)
                    armed_flag = M.MAV_MODE_FLAG_SAFETY_ARMED if st.armed else 0
                    self._issue(t, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | armed_flag,
                                MainMode.OFFBOARD, 0)
            else:
                self._settled_since = None
            if self.phase == Phase.SETTLE and self._timed_out(t, self.tol.settle_timeout_s):
                self._fail(t, "did not settle at the path start")
        elif phase == Phase.OFFBOARD:
            result = self._command_result(t, out)
            if result == M.MAV_RESULT_ACCEPTED:
                self._enter(Phase.FOLLOW, t)
                try:
                    self.follower.reset(state)
                except FollowerError as why:
                    self._fail(t, str(why))
            elif result is not None:
                self._fail(t, f"OFFBOARD refused ({result})")
        if self.phase == Phase.FOLLOW:
            setpoint = self._follow(state, out)
            if setpoint is not None:
                return out, setpoint
        if self.phase == Phase.LAND:
            result = self._command_result(t, out)
            if result is not None and result != M.MAV_RESULT_ACCEPTED:
                self._issue(t, M.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN)
            if st.landed_state == M.MAV_LANDED_STATE_ON_GROUND and self._command is None:
                self._enter(Phase.DISARM, t)
                self._issue(t, M.MAV_CMD_COMPONENT_ARM_DISARM, 0)
            elif self._timed_out(t, self.tol.land_timeout_s):
                self._fail(t, "did not land")
        if self.phase == Phase.DISARM:
            result = self._command_result(t, out)
            if result == M.MAV_RESULT_ACCEPTED:
                self._enter(Phase.DONE, t)
            elif result is not None:
                self._fail(t, f"disarm refused ({result})")
        return out, self._hold_setpoint(state)

    def _follow(self, state: VehicleState, out: list):
        rec = self.record
        try:
            t0 = time.perf_counter_ns()
            setpoint = self.follower.update(state)
            rec.compute_ns.append(time.perf_counter_ns() - t0)
        except FollowerError as why:
            self._fail(state.t, str(why))
            self._begin_landing(state, out, failed=True)
            return None
        gamma = self.follower.gamma
        while gamma >= self.path.gamma_start + (len(rec.lap_times) + 1) * self.lap_gamma - 1e-12:
            rec.lap_times.append(state.t)
        if gamma >= self.stop_gamma:
            self._begin_landing(state, out)
        return setpoint

    def _begin_landing(self, state: VehicleState, out: list, failed: bool = False) -> None:
        self._hold = PositionYaw(state.x, state.y, state.z, state.psi)
        if not failed:
            self._enter(Phase.LAND, state.t)
        self._issue(state.t, M.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, NAN, NAN, NAN)
        self._command_result(state.t, out)
        if failed:  # keep landing even though the flight failed
            self.phase = Phase.LAND

    def _hold_setpoint(self, state: VehicleState) -> PositionYaw:
        if self.phase in (Phase.LAND, Phase.DISARM, Phase.DONE, Phase.FAILED):
            if self._hold is None:
                self._hold = PositionYaw(state.x, state.y, state.z, state.psi)
            return self._hold
        return self.start


class AirborneRun:
    """One run of a campaign: the simulator has just put the vehicle somewhere in the air; take it
    over at the first sample and follow the path for ``duration_s`` simulated seconds.

    The autopilot is re-initialised through MAVLink in the first answer: disarm and arm again (forced,
    in the air), which resets its integrators, and OFFBOARD; the follower's first setpoint closes the
    same batch, so everything takes effect at the run's first control tick."""

    def __init__(self, link: OffboardLink, follower: Follower, duration_s: float, lap_gamma: float):
        self.link = link
        self.follower = follower
        self.path = follower.path
        self.duration = duration_s
        self.lap_gamma = lap_gamma
        self.record = FlightRecord()
        self.t0: float | None = None
        self.phase = Phase.PREPARE
        self._hold: PositionYaw | None = None

    @property
    def finished(self) -> bool:
        return self.phase in (Phase.DONE, Phase.FAILED)

    def step(self, state: VehicleState):
        rec = self.record
        rec.samples += 1
        t = state.t
        out: list = []
        st = self.link.status
        if self.t0 is None:
            self.t0 = t
            rec.events["reinit"] = t
            for command in (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE):
                st.acks.pop(command, None)
            force = 21196
            out += [self.link.command_message(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, force),
                    self.link.command_message(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, force),
                    self.link.command_message(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                                              | M.MAV_MODE_FLAG_SAFETY_ARMED, MainMode.OFFBOARD, 0)]
            try:
                self.follower.reset(state)
            except FollowerError as why:
                return self._fail(state, out, str(why))
            rec.events["follow"] = t
            self.phase = Phase.FOLLOW
        elif self.phase == Phase.FOLLOW and t - self.t0 > 1.0:
            refused = [c for c in (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_SET_MODE)
                       if st.acks.get(c) != M.MAV_RESULT_ACCEPTED]
            if refused:
                return self._fail(state, out, f"re-initialisation not acknowledged: commands {refused}")
        if self.phase != Phase.FOLLOW:
            return out, self._hold_setpoint(state)
        if t - self.t0 >= self.duration - 1e-9:
            rec.events["done"] = t
            self.phase = Phase.DONE
            return out, self._hold_setpoint(state)
        try:
            t_start = time.perf_counter_ns()
            setpoint = self.follower.update(state)
            rec.compute_ns.append(time.perf_counter_ns() - t_start)
        except FollowerError as why:
            return self._fail(state, out, str(why))
        while self.follower.gamma >= self.path.gamma_start + (len(rec.lap_times) + 1) * self.lap_gamma - 1e-12:
            rec.lap_times.append(t)
        return out, setpoint

    def _fail(self, state: VehicleState, out: list, why: str):
        log.error("run failed: %s", why)
        self.record.failure = why
        self.record.events.setdefault("failed", state.t)
        self.phase = Phase.FAILED
        return out, self._hold_setpoint(state)

    def _hold_setpoint(self, state: VehicleState) -> PositionYaw:
        if self._hold is None:
            self._hold = PositionYaw(state.x, state.y, state.z, state.psi)
        return self._hold


def flight_document(plan, path_name: str, laps: float | None, rate_hz: float, lockstep: bool,
                    params: dict) -> dict:
    """The flight record as JSON for the metrics: follower, settings, events, compute time."""
    f, rec = plan.follower, plan.record
    return {
        "follower": f.name,
        "path": path_name,
        "laps": laps,
        "duration_s": getattr(plan, "duration", None),
        "rate_hz": rate_hz,
        "lockstep": lockstep,
        "params": {k: v for k, v in params.items() if isinstance(v, (int, float, str, bool))},
        "variants": f.variants(),
        "phase": plan.phase.value,
        "failure": rec.failure,
        "events": rec.events,
        "lap_times": rec.lap_times,
        "samples": rec.samples,
        "compute": rec.compute_summary(),
        "path_spec": plan.path.describe(),
        "lap_gamma": plan.lap_gamma,
        "gamma_final": f.gamma if math.isfinite(f.gamma) else None,
    }
