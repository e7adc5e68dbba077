"""Arming, flight modes, failsafes and the land detector (a small PX4 commander + navigator).

Each control tick ``update`` turns the mode and the latest setpoints into a ``Demand`` for the
controllers: motors off, motors idle, a target for the Table 3 cascade, or a thrust/torque setpoint
passed straight to the mixer (offboard actuator control).  All timers run on simulated time.

Modes (PX4 names): POSCTL and AUTO.LOITER hold a position (there is no RC), AUTO.TAKEOFF climbs on a
ramp and then holds, AUTO.LAND descends at MPC_LAND_SPEED, AUTO.RTL climbs, returns and lands,
AUTO.MISSION flies the uploaded mission, OFFBOARD follows SET_POSITION_TARGET_LOCAL_NED or
SET_ACTUATOR_CONTROL_TARGET.  Offboard loss (no setpoint for COM_OF_LOSS_T): hold for
QP_OFB_HOLD_T, then land; landed vehicles disarm after COM_DISARM_LAND.  Data-link loss, the battery
and the geofence are watched by autopilot.failsafes; the commander tells their events and takes their
actions (Hold, Return, Land), each only if stronger than the one already in force.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from enum import Enum, IntEnum
from typing import NamedTuple

from autopilot.cascade import CascadeTarget, Horizontal
from autopilot.estimator import Estimate
from autopilot.failsafes import Action, FailsafeEvent, Failsafes
from autopilot.mission import HandOver
from autopilot.params import ParamStore
from autopilot.setpoints import MotionSetpoint, VelocityFrame
from quadpath_interfaces.mavlink import mavlink
from quadpath_interfaces.px4 import FlightMode
from quadpath_interfaces.records import ThrustTorque

log = logging.getLogger(__name__)

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED

INFO, WARNING, CRITICAL = mavlink.MAV_SEVERITY_INFO, mavlink.MAV_SEVERITY_WARNING, mavlink.MAV_SEVERITY_CRITICAL

LANDED_SPEED = 0.1  # m/s: below this, and on the ground or pushing down, the vehicle has landed
LANDED_TIME = 0.5  # s the landed condition must hold
LIFTOFF_HEIGHT = 0.1  # m above the ground altitude: airborne
TAKEOFF_REACHED = 0.1  # m from the take-off altitude: take-off done
MIN_TAKEOFF_QUIET_M = 0.1  # m: a requested take-off altitude this close below the minimum is raised silently (PX4)


class LandedState(IntEnum):
    """MAV_LANDED_STATE."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class DemandKind(str, Enum):
    """What the controllers do this tick."""

    OFF = "off"  # motors stopped
    IDLE = "idle"  # motors at QP_IDLE_THR (armed on the ground)
    CASCADE = "cascade"  # the Table 3 cascade tracks a CascadeTarget
    THRUST_TORQUE = "thrust-torque"  # a ThrustTorque straight to the mixer (offboard actuator control)


class RtlPhase(str, Enum):
    CLIMB = "climb"  # to RTL_RETURN_ALT (or stay higher) where RTL began
    RETURN = "return"  # over home at that altitude, then AUTO.LAND


class Demand(NamedTuple):
    kind: DemandKind
    target: CascadeTarget | ThrustTorque | None = None


OFF = Demand(DemandKind.OFF)
IDLE = Demand(DemandKind.IDLE)


class CommanderView(NamedTuple):
    """The commander as telemetry sees it (HEARTBEAT, EXTENDED_SYS_STATE, SYS_STATUS, status)."""

    mode: FlightMode
    armed: bool
    failsafe: str | None
    landed: bool
    landed_state: LandedState
    offboard_direct_actuators: bool


class Commander:
    def __init__(self, params: ParamStore, notify: Callable[[int, str], None]):
        self.params = params
        self.notify = notify
        self.armed = False
        self.mode = FlightMode.LOITER
        self.landed = True
        self.ground_altitude = 0.0
        self.failsafe: str | None = None
        self.mission = None  # autopilot.mission.MissionRunner, set by the flight controller
        self.failsafes: Failsafes | None = None  # the monitors, set by the flight controller
        self.home_xy = (0.0, 0.0)
        self._hold: tuple[float, float, float, float] | None = None  # x, y, z, ψ (paper)
        self._takeoff: tuple[float, float, float, float] | None = None
        self._ramp_z = 0.0
        self._land_xy: tuple[float, float] | None = None
        self._land_yaw = 0.0
        self._offboard = None  # MotionSetpoint | ThrustTorque
        self._offboard_t = -math.inf
        self._offboard_ref: list[float] | None = None  # [x, y, z, ψ] latched for missing components
        self._failsafe_t = 0.0
        self._armed_t = 0.0
        self._landed_t = 0.0
        self._landed_candidate_t: float | None = None
        self._took_off = False
        self._rtl_phase: RtlPhase | None = None
        self.reset_controllers = False  # read and cleared by the flight controller
        self.sensors_ok: Callable[[], bool] = lambda: True  # the flight controller's simulator watch

    # --- commands -------------------------------------------------------------------------------
    def arm(self, t: float, est: Estimate | None, force: bool = False) -> int:
        if self.armed:
            return ACCEPTED
        if est is None:
            self.notify(CRITICAL, "Arming denied: no state estimate")
            return DENIED
        if not force:
            if not self.sensors_ok():
                self.notify(CRITICAL, "Arming denied: sensors lost (simulator)")
                return DENIED
            if not self.landed:
                self.notify(CRITICAL, "Arming denied: not landed")
                return DENIED
            if self.mode in (FlightMode.LAND, FlightMode.RTL):
                self.notify(CRITICAL, f"Arming denied: {self.mode.label}")
                return DENIED
            if self.mode == FlightMode.OFFBOARD and not self.offboard_alive(t):
                self.notify(CRITICAL, "Arming denied: no offboard setpoints")
                return DENIED
            s, (hx, hy) = est.state, self.home_xy
            refusal = None if self.failsafes is None else self.failsafes.arming_refusal(t, s.x - hx, s.y - hy, s.z)
            if refusal is not None:  # PX4's pre-arm checks (a forced arm skips them, as PX4's does)
                self.notify(CRITICAL, refusal)
                return DENIED
        self.armed = True
        self._armed_t = t
        self._took_off = False
        self.failsafe = None
        self.reset_controllers = True
        s = est.state
        if self._hold is None or self.landed:
            self._hold = (s.x, s.y, s.z, s.psi)
        self.notify(INFO, "Armed")
        return ACCEPTED

    def disarm(self, t: float, force: bool = False, reason: str = "") -> int:
        if not self.armed:
            return ACCEPTED
        if not self.landed and not force:
            self.notify(CRITICAL, "Disarming denied: in air")
            return DENIED
        self.armed = False
        self.failsafe = None
        self._offboard_ref = None
        if self.mode in (FlightMode.LAND, FlightMode.RTL, FlightMode.TAKEOFF):
            self.mode = FlightMode.LOITER
        self.notify(INFO, f"Disarmed{': ' + reason if reason else ''}")
        return ACCEPTED

    def set_mode(self, mode: FlightMode, t: float, est: Estimate | None) -> int:
        if mode == self.mode:
            if mode == FlightMode.MISSION and est is not None and self.mission is not None:
                self.mission.start(t, est.state)  # MISSION_START again: go on from the (new) current item
            return ACCEPTED
        if est is None:
            return TEMPORARILY_REJECTED
        if mode == FlightMode.OFFBOARD and not self.offboard_alive(t):
            self.notify(CRITICAL, "Offboard denied: no setpoint stream")
            return DENIED
        if mode == FlightMode.TAKEOFF:
            return self.takeoff(t, est, None, None)
        if mode == FlightMode.MISSION and (self.mission is None or not self.mission.has_items):
            self.notify(CRITICAL, "Mission denied: no mission")
            return DENIED
        self._enter(mode, t, est)
        return ACCEPTED

    def takeoff(self, t: float, est: Estimate | None, altitude: float | None, yaw: float | None) -> int:
        """AUTO.TAKEOFF to ``altitude`` (m above home; None = MIS_TAKEOFF_ALT), ψ ``yaw`` (None = now)."""
        if est is None:
            return TEMPORARILY_REJECTED
        if not self.armed:
            self.notify(CRITICAL, "Takeoff denied: disarmed")
            return DENIED
        s = est.state
        target_z = self._takeoff_altitude(altitude, s.z)
        self._takeoff = (s.x, s.y, target_z, s.psi if yaw is None else yaw)
        self._ramp_z = s.z
        self._switch(FlightMode.TAKEOFF)
        return ACCEPTED

    def _takeoff_altitude(self, requested: float | None, now_z: float) -> float:
        """As PX4's navigator (v1.14 takeoff.cpp): at least the minimum, MIS_TAKEOFF_ALT above home
        (told; a request more than 10 cm below it is warned of), and never down from where the vehicle is."""
        minimum = self.params["MIS_TAKEOFF_ALT"]
        if requested is None:
            target = minimum
            self.notify(INFO, f"Using minimum takeoff altitude: {minimum:.2f} m")
        elif requested < minimum:
            target = minimum
            if requested < minimum - MIN_TAKEOFF_QUIET_M:
                self.notify(CRITICAL, f"Using minimum takeoff altitude: {minimum:.2f} m")
        else:
            target = requested
        if target < now_z:
            target = now_z
            self.notify(CRITICAL, "Already higher than takeoff altitude")
        return target

    def land(self, t: float, est: Estimate | None) -> int:
        if est is None:
            return TEMPORARILY_REJECTED
        self._enter(FlightMode.LAND, t, est)
        return ACCEPTED

    def reposition(self, t: float, est: Estimate | None, x: float | None, y: float | None, z: float | None,
                   yaw: float | None) -> int:
        """DO_REPOSITION: hold at a new place (components left None keep the current ones)."""
        if est is None or not self.armed or self.landed:
            return DENIED
        s = est.state
        hx, hy, hz, hpsi = self._hold or (s.x, s.y, s.z, s.psi)
        self._switch(FlightMode.LOITER)
        self._hold = (hx if x is None else x, hy if y is None else y, hz if z is None else z,
                      hpsi if yaw is None else yaw)
        return ACCEPTED

    def offboard_setpoint(self, setpoint: MotionSetpoint | ThrustTorque, t: float) -> None:
        """Every valid setpoint is proof of life; it steers only in OFFBOARD."""
        if type(setpoint) is not type(self._offboard):
            self._offboard_ref = None
        self._offboard = setpoint
        self._offboard_t = t

    def offboard_alive(self, t: float) -> bool:
        return self._offboard is not None and t - self._offboard_t <= self.params["COM_OF_LOSS_T"]

    @property
    def offboard_direct_actuators(self) -> bool:
        """The offboard client commands thrust and torques: the attitude controller is bypassed."""
        return isinstance(self._offboard, ThrustTorque)

    # --- mode switching -------------------------------------------------------------------------
    def _switch(self, mode: FlightMode) -> None:
        if mode != self.mode:
            self.mode = mode
            self.notify(INFO, f"Mode {mode.label}")

    def _enter(self, mode: FlightMode, t: float, est: Estimate) -> None:
        s = est.state
        if mode in (FlightMode.LOITER, FlightMode.POSCTL):
            self._hold = (s.x, s.y, s.z, s.psi)
        elif mode == FlightMode.LAND:
            self._land_xy, self._land_yaw, self._ramp_z = (s.x, s.y), s.psi, s.z
        elif mode == FlightMode.OFFBOARD:
            self._offboard_ref = None
            self.failsafe = None
        elif mode == FlightMode.RTL:
            self._rtl_phase = RtlPhase.CLIMB
            self._hold = (s.x, s.y, max(s.z, self.params["RTL_RETURN_ALT"]), s.psi)
        elif mode == FlightMode.MISSION:
            self.mission.start(t, s)
        self._switch(mode)

    # --- every tick -----------------------------------------------------------------------------
    def update(self, t: float, est: Estimate | None, dt: float) -> Demand:
        if est is not None and self.failsafes is not None:
            self._watch(t, est)
        if est is None or not self.armed:
            if est is not None:
                self._detect_landing(t, est, None)
            return OFF
        s = est.state
        self._failsafes(t, est)
        if not self.armed:
            return OFF
        demand = self._demand(t, est, dt)
        self._detect_landing(t, est, demand)
        if self.landed:
            if self.mode == FlightMode.TAKEOFF or (self.mode == FlightMode.OFFBOARD and demand.kind != DemandKind.IDLE):
                return demand  # trying to leave the ground
            if self.mode == FlightMode.MISSION and self.mission is not None and self.mission.wants_climb(s):
                return demand
            return IDLE
        return demand

    def _watch(self, t: float, est: Estimate) -> None:
        """The monitors' events: told on every link, their actions taken while armed."""
        s = est.state
        hx, hy = self.home_xy
        for event in self.failsafes.update(t, s.x - hx, s.y - hy, s.z, self.armed):
            self.notify(event.severity, event.text)
            if self.armed and event.action >= Action.HOLD:
                self._failsafe_action(event, t, est)

    def _failsafe_action(self, event: FailsafeEvent, t: float, est: Estimate) -> None:
        action = event.action
        if self.landed and action == Action.RETURN:
            action = Action.LAND  # nowhere to return to from the ground: land (and so disarm)
        in_force = {FlightMode.LAND: Action.LAND, FlightMode.RTL: Action.RETURN}.get(
            self.mode, Action.HOLD if self.failsafe and self.mode == FlightMode.LOITER else Action.NONE)
        if action <= in_force:
            return  # never from a landing back to a return or a hold
        self.failsafe, self._failsafe_t = event.failsafe, t
        mode = {Action.HOLD: FlightMode.LOITER, Action.RETURN: FlightMode.RTL, Action.LAND: FlightMode.LAND}[action]
        self._enter(mode, t, est)

    def _failsafes(self, t: float, est: Estimate) -> None:
        p = self.params
        if self.mode == FlightMode.OFFBOARD and not self.offboard_alive(t):
            self.failsafe, self._failsafe_t = "offboard-loss", t
            self.notify(CRITICAL, "Failsafe: offboard lost, holding")
            self._enter(FlightMode.LOITER, t, est)
        if self.failsafe == "offboard-loss" and self.mode == FlightMode.LOITER \
                and t - self._failsafe_t >= p["QP_OFB_HOLD_T"] and not self.landed:
            self.notify(CRITICAL, "Failsafe: landing")
            self._enter(FlightMode.LAND, t, est)
        if self.landed:
            limit = p["COM_DISARM_LAND"] if self._took_off else p["COM_DISARM_PRFLT"]
            since = self._landed_t if self._took_off else self._armed_t
            busy = self.mode == FlightMode.TAKEOFF or (self.mode == FlightMode.OFFBOARD and self.offboard_alive(t))
            if limit >= 0 and t - since >= limit and not busy:
                self.disarm(t, reason="landed" if self._took_off else "no takeoff")

    def _demand(self, t: float, est: Estimate, dt: float) -> Demand:
        """This tick's demand, in two steps: first the hand-overs this tick's progress makes (a
        mission to AUTO.LAND / AUTO.RTL / Hold, an RTL arriving over home to AUTO.LAND), then the
        demand of the mode that results, computed once."""
        s = est.state
        if self.mode == FlightMode.MISSION and self.mission is not None:
            step = self.mission.update(t, s, dt)
            if isinstance(step, CascadeTarget):
                return Demand(DemandKind.CASCADE, step)
            self._mission_hand_over(step, t, est)
        if self.mode == FlightMode.RTL and self._rtl_arrived(s):
            self._enter(FlightMode.LAND, t, est)
            self._land_xy = self.home_xy  # descend over home, not where the acceptance radius began
            dt = 0.0  # the descent ramp starts from where the vehicle is
        return self._mode_demand(s, dt)

    def _mission_hand_over(self, step: HandOver, t: float, est: Estimate) -> None:
        if step == HandOver.LAND:
            self._enter(FlightMode.LAND, t, est)
            self._land_xy = self.mission.target_xy  # the land item's position, not where its radius began
        elif step == HandOver.RTL:
            self._enter(FlightMode.RTL, t, est)
        else:
            self._enter(FlightMode.LOITER, t, est)

    def _rtl_arrived(self, s) -> bool:
        """RTL's progress: climb (or stay higher) where it began, then return over home at that
        altitude; True once there.  One phase change per tick."""
        hx, hy = self.home_xy
        _, _, z, yaw = self._hold
        if self._rtl_phase == RtlPhase.CLIMB:
            if s.z >= z - 0.3:
                self._rtl_phase = RtlPhase.RETURN
                self._hold = (hx, hy, z, yaw)
            return False
        return self._rtl_phase == RtlPhase.RETURN and math.hypot(s.x - hx, s.y - hy) < self.params["NAV_ACC_RAD"]

    def _mode_demand(self, s, dt: float) -> Demand:
        """The demand of the current mode (no mode changes here but take-off's end)."""
        mode = self.mode
        if mode == FlightMode.TAKEOFF:
            x, y, z, yaw = self._takeoff
            self._ramp_z = min(self._ramp_z + self.params["MPC_TKO_SPEED"] * dt, z)
            if abs(s.z - z) < TAKEOFF_REACHED:
                self._hold = self._takeoff
                self._switch(FlightMode.LOITER)  # this tick still climbs on the ramp
            return Demand(DemandKind.CASCADE, CascadeTarget(Horizontal.POSITION, x, y, self._ramp_z, yaw))
        if mode == FlightMode.LAND:
            self._ramp_z -= self.params["MPC_LAND_SPEED"] * dt
            x, y = self._land_xy
            return Demand(DemandKind.CASCADE, CascadeTarget(Horizontal.POSITION, x, y, self._ramp_z, self._land_yaw))
        if mode == FlightMode.OFFBOARD:
            return self._offboard_demand(s, dt)
        x, y, z, yaw = self._hold or (s.x, s.y, s.z, s.psi)  # Hold, POSCTL, RTL (its hold moves home)
        return Demand(DemandKind.CASCADE, CascadeTarget(Horizontal.POSITION, x, y, z, yaw))

    def _offboard_demand(self, s, dt: float) -> Demand:
        sp = self._offboard
        if isinstance(sp, ThrustTorque):
            return Demand(DemandKind.THRUST_TORQUE, sp)
        ref = self._offboard_ref
        if ref is None:
            ref = self._offboard_ref = [s.x, s.y, s.z, s.psi]
        if sp.altitude is not None:
            ref[2] = sp.altitude
        elif sp.climb_rate is not None:
            ref[2] += sp.climb_rate * dt
        if sp.yaw is not None:
            ref[3] = sp.yaw
        elif sp.yaw_rate is not None:
            ref[3] += sp.yaw_rate * dt
        if sp.position_xy is not None:
            ref[0], ref[1] = sp.position_xy
            world_ff = sp.velocity_xy is not None and sp.velocity_frame == VelocityFrame.WORLD
            ff = sp.velocity_xy if world_ff else (0.0, 0.0)
            target = CascadeTarget(Horizontal.POSITION, ref[0], ref[1], ref[2], ref[3], ff[0], ff[1])
            return Demand(DemandKind.CASCADE, target)
        if sp.velocity_xy is not None:
            ref[0], ref[1] = s.x, s.y  # hold here if the velocity stream stops commanding x, y
            axes = Horizontal.VELOCITY_BODY if sp.velocity_frame == VelocityFrame.BODY else Horizontal.VELOCITY_WORLD
            return Demand(DemandKind.CASCADE, CascadeTarget(axes, sp.velocity_xy[0], sp.velocity_xy[1], ref[2], ref[3]))
        return Demand(DemandKind.CASCADE, CascadeTarget(Horizontal.POSITION, ref[0], ref[1], ref[2], ref[3]))

    # --- land detector --------------------------------------------------------------------------
    def _detect_landing(self, t: float, est: Estimate, demand: Demand | None) -> None:
        s = est.state
        height = s.z - self.ground_altitude
        if self.landed:
            if self.armed and height > LIFTOFF_HEIGHT:
                self.landed = False
                self._took_off = True
                self._landed_candidate_t = None
            return
        slow = s.speed() < LANDED_SPEED
        # Landing on something higher than home: only AUTO.LAND keeps pushing down past the vehicle;
        # a hovering vehicle at the top of an overshoot is slow too, but not landed.
        pushing_down = (self.mode == FlightMode.LAND and demand is not None and demand.kind == DemandKind.CASCADE
                        and demand.target.z < s.z - 0.3)
        if slow and (height < LIFTOFF_HEIGHT or pushing_down or not self.armed):
            if self._landed_candidate_t is None:
                self._landed_candidate_t = t
            elif t - self._landed_candidate_t >= LANDED_TIME:
                self.landed = True
                self.ground_altitude = s.z
                self._landed_t = t
                self.reset_controllers = True
                if self.armed:
                    self.notify(INFO, "Landing detected")
        else:
            self._landed_candidate_t = None

    def view(self) -> CommanderView:
        return CommanderView(self.mode, self.armed, self.failsafe, self.landed, self.landed_state,
                             self.offboard_direct_actuators)

    @property
    def landed_state(self) -> LandedState:
        if self.landed:
            return LandedState.ON_GROUND
        if self.mode == FlightMode.TAKEOFF:
            return LandedState.TAKEOFF
        if self.mode == FlightMode.LAND:
            return LandedState.LANDING
        return LandedState.IN_AIR
