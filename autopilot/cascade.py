"""The survey's Table 3 autopilot, wired exactly as Quad-Sim's position-control model
(reference/quadsim-model-facts.md §5), in Quad-Sim's frames (world z up, body y left):

    position error --(rotate by ψ, gain 1)--> body velocity demand (u_d, v_d)
    θ_cmd = sat( Kp (u_d − U) − Kd dU/dt , ±12° )        φ_cmd = sat( −[Kp (v_d − V) − Kd dV/dt] , ±12° )
    u_φ, u_θ, u_ψ = attitude PIDs (rad -> % correction, D on the measured body rate)
    u_z = hover % + altitude PID (m -> %, D on the measured climb rate)
    mixer ("+" or "X") -> motor %, clipped to 0..100 %

The yaw error is wrapped to ±π: the followers keep |ψ_ref − ψ| ≤ π (Algorithms 2–4), so this is the
same as Quad-Sim's unwrapped error while it also survives ψ crossing ±π between two setpoints.
"""

from __future__ import annotations

import math
from enum import Enum
from typing import NamedTuple

from autopilot.estimator import Estimate
from autopilot.mixer import mix_corrections
from autopilot.params import ParamStore
from autopilot.pid import PID
from quadpath_interfaces.airframe import Airframe
from quadpath_interfaces.frames import wrap_pi


class Horizontal(str, Enum):
    """How a CascadeTarget's (hx, hy) are read (the values are the status JSON's words)."""

    POSITION = "position"  # x, y in m, plus a world-velocity feed-forward ff
    VELOCITY_WORLD = "velocity-world"  # ẋ, ẏ
    VELOCITY_BODY = "velocity-body"  # u, v: forward and left, relative to the current heading


class CascadeTarget(NamedTuple):
    """What the cascade tracks, paper world frame; ``horizontal`` says how (hx, hy) are read."""

    horizontal: Horizontal
    hx: float
    hy: float
    z: float  # altitude reference, m (up)
    yaw: float  # ψ reference, rad
    ff_x: float = 0.0
    ff_y: float = 0.0


class CascadeReferences(NamedTuple):
    """The references the cascade computed in its last update (ATTITUDE_TARGET, status)."""

    u_d: float  # body velocity demand, m/s
    v_d: float
    phi_cmd: float  # attitude commands, rad
    theta_cmd: float
    yaw_ref: float
    z_ref: float  # altitude reference, m
    u_z: float  # collective, %


class Table3Cascade:
    def __init__(self, params: ParamStore, airframe: Airframe):
        self.params = params
        self.layout = airframe.layout
        self.roll = PID(0, 0, 0, 0)
        self.pitch = PID(0, 0, 0, 0)
        self.yaw = PID(0, 0, 0, 0)
        self.altitude = PID(0, 0, 0, 0)
        self._load_gains()
        params.on_change(lambda name, value: self._load_gains())
        self.last: CascadeReferences | None = None

    def _load_gains(self) -> None:
        p = self.params
        for pid, key in ((self.roll, "ROLL"), (self.pitch, "PITCH"), (self.yaw, "YAW"), (self.altitude, "ALT")):
            pid.kp, pid.ki, pid.kd = p[f"QP_{key}_KP"], p[f"QP_{key}_KI"], p[f"QP_{key}_KD"]
            pid.i_limit = p[f"QP_{key}_IMAX"]
        self.vel_kp, self.vel_kd = p["QP_VEL_KP"], p["QP_VEL_KD"]
        self.tilt_max = math.radians(p["QP_TILT_MAX"])
        self.pos_kp = p["QP_POS_KP"]
        self.vel_max = p["MPC_XY_VEL_MAX"]
        self.hover = p["QP_HOVER_THR"]

    def reset(self) -> None:
        for pid in (self.roll, self.pitch, self.yaw, self.altitude):
            pid.reset()

    def body_velocity_demand(self, s, target: CascadeTarget) -> tuple[float, float]:
        """(u_d, v_d): Quad-Sim's position controller rotates world errors by the measured ψ."""
        if target.horizontal == Horizontal.VELOCITY_BODY:
            return target.hx, target.hy
        c, sn = math.cos(s.psi), math.sin(s.psi)
        if target.horizontal == Horizontal.POSITION:
            ex = self.pos_kp * (target.hx - s.x) + target.ff_x
            ey = self.pos_kp * (target.hy - s.y) + target.ff_y
            norm = math.hypot(ex, ey)
            if norm > self.vel_max:  # a far waypoint must not demand an absurd speed
                ex, ey = ex * self.vel_max / norm, ey * self.vel_max / norm
        else:
            ex, ey = target.hx, target.hy
        return ex * c + ey * sn, -ex * sn + ey * c

    def update(self, est: Estimate, target: CascadeTarget, dt: float) -> list[float]:
        s = est.state
        u_d, v_d = self.body_velocity_demand(s, target)
        lim = self.tilt_max
        theta_cmd = self.vel_kp * (u_d - s.u) - self.vel_kd * est.du
        phi_cmd = -(self.vel_kp * (v_d - s.v) - self.vel_kd * est.dv)
        theta_cmd = min(max(theta_cmd, -lim), lim)
        phi_cmd = min(max(phi_cmd, -lim), lim)
        u_phi = self.roll.update(phi_cmd - s.phi, s.p, dt)
        u_theta = self.pitch.update(theta_cmd - s.theta, s.q, dt)
        u_psi = self.yaw.update(wrap_pi(target.yaw - s.psi), s.r, dt)
        u_z = self.hover + self.altitude.update(target.z - s.z, est.climb_rate, dt)
        self.last = CascadeReferences(u_d, v_d, phi_cmd, theta_cmd, target.yaw, target.z, u_z)
        return [min(max(m, 0.0), 100.0) for m in mix_corrections(self.layout, u_z, u_phi, u_theta, u_psi)]
