"""What 3D-NLGL and 3D Carrot-Chasing share (Algorithms 3 and 4): the forward-only closest point,
and references that face the vehicle toward a virtual target point (VTP) on the path.

The two differ only in where the VTP is (``virtual_target``) and in how the forward speed is scaled
(line 11 of Algorithm 3, line 8 of Algorithm 4)."""

from __future__ import annotations

import math
from abc import abstractmethod

from guidance.followers.base import Follower, FollowerOutput, FollowerStatus
from guidance.followers.table4 import PARAMS_FILE
from guidance.parameters import Param
from guidance.paths import ClosestPoint
from quadpath_interfaces.frames import unwrap_near
from quadpath_interfaces.records import VehicleState, VelocityAltitudeYaw

V_PATH = Param("v_path_mps", doc="V_path: the speed the follower scales its forward command by", unit="m/s",
               above=0.0, maximum=10.0)


class GeometricFollower(Follower):
    output = FollowerOutput.VELOCITY_ALTITUDE_YAW
    default_rate_hz = 50.0
    defaults_file = PARAMS_FILE

    def __init__(self, path, params=None, airframe=None):
        super().__init__(path, params, airframe)
        self.v_path = float(self.params["v_path_mps"])
        self.gamma_prev = path.gamma_start
        self._closest: ClosestPoint | None = None
        self._gamma_vtp = path.gamma_start
        self._yaw_ref: float | None = None

    def reset(self, state: VehicleState) -> None:
        self.gamma_prev = self.path.gamma_start  # line 1: γ_prev = 0 (the path's start)
        self._closest = None
        self._yaw_ref = None

    @property
    def gamma(self) -> float:
        return self.gamma_prev

    @abstractmethod
    def virtual_target(self, p, closest: ClosestPoint) -> float:
        """γ_VTP."""

    @abstractmethod
    def forward_speed(self, d_vtp_xy: float, d_vtp: float) -> float:
        """u_ref."""

    def update(self, state: VehicleState) -> VelocityAltitudeYaw:
        path = self.path
        p = (state.x, state.y, state.z)
        closest = path.progress(p, self.gamma_prev)  # lines 2–3: d_min, γ_dmin on [γ_prev, γ_f]
        g_vtp = self.virtual_target(p, closest)
        vx, vy, vz = path.point(g_vtp)
        dx, dy = vx - state.x, vy - state.y
        d_xy = math.hypot(dx, dy)
        d_vtp = math.sqrt(d_xy * d_xy + (vz - state.z) ** 2)
        if d_xy > 1e-9:  # line 8: face the VTP, |ψ_ref − ψ| ≤ π
            self._yaw_ref = unwrap_near(math.atan2(dy, dx), state.psi)
        elif self._yaw_ref is None:  # VTP straight above or below: keep the heading
            self._yaw_ref = state.psi
        else:
            self._yaw_ref = unwrap_near(self._yaw_ref, state.psi)
        z_ref = path.point(closest.gamma)[2]  # line 9: z_d(γ_dmin)
        self.gamma_prev = closest.gamma
        self._closest, self._gamma_vtp = closest, g_vtp
        return VelocityAltitudeYaw(self.forward_speed(d_xy, d_vtp), 0.0, z_ref, self._yaw_ref)  # v_ref = 0

    def status(self) -> FollowerStatus:
        c = self._closest
        return FollowerStatus(self.gamma_prev, None if c is None else c.distance, self._gamma_vtp, self._yaw_ref)
