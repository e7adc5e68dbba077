"""The state estimate.  For now it is the simulator's ground truth (ODOMETRY at float precision)
plus the accelerometer, converted once into the paper's frames for the Table 3 cascade."""

from __future__ import annotations

import math
from typing import NamedTuple

from quadpath_interfaces.frames import flip, quaternion_to_euler
from quadpath_interfaces.records import VehicleState


class Estimate(NamedTuple):
    state: VehicleState  # paper frames
    du: float  # dU/dt, body-x acceleration: Quad-Sim's velocity-loop D signal
    dv: float  # dV/dt
    climb_rate: float  # ż, world z up: the altitude loop's D signal
    quaternion: tuple[float, float, float, float]  # NED body->world, for telemetry
    velocity_ned: tuple[float, float, float]
    acceleration_frd: tuple[float, float, float]  # specific force as measured


class GroundTruthEstimator:
    def __init__(self, gravity: float = 9.81):
        self.gravity = gravity
        self._odometry = None
        self._accel = (0.0, 0.0, -gravity)
        self.estimate: Estimate | None = None

    @property
    def valid(self) -> bool:
        return self.estimate is not None

    def on_odometry(self, msg) -> None:
        self._odometry = msg

    def on_accel(self, xacc: float, yacc: float, zacc: float) -> None:
        self._accel = (xacc, yacc, zacc)

    def update(self, t: float) -> Estimate | None:
        o = self._odometry
        if o is None:
            return None
        qw, qx, qy, qz = o.q
        state = VehicleState.from_ned(t, (o.x, o.y, o.z), (o.vx, o.vy, o.vz),
                                      (o.rollspeed, o.pitchspeed, o.yawspeed),
                                      quaternion_to_euler(qw, qx, qy, qz))
        fx, fy, _ = flip(*self._accel)  # specific force, paper body frame
        g = self.gravity
        u, v, w, p, q, r = state.u, state.v, state.w, state.p, state.q, state.r
        sf, cf = math.sin(state.phi), math.cos(state.phi)
        st, ct = math.sin(state.theta), math.cos(state.theta)
        # v̇ = f + g^B − ω × v (eq. 1), g^B = (g sθ, −g cθ sφ, −g cθ cφ)
        du = fx + g * st - (q * w - r * v)
        dv = fy - g * ct * sf - (r * u - p * w)
        climb = -st * u + ct * sf * v + ct * cf * w
        vel_world = state.world_velocity()
        self.estimate = Estimate(state, du, dv, climb, (qw, qx, qy, qz), flip(*vel_world), self._accel)
        return self.estimate
