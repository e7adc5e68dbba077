"""Small typed records handed across boundaries (state, setpoints).

Everything here is in the paper's frames (world z up, body x forward / y left / z up), the frame
the equations of the survey are written in.  Conversion from and to MAVLink's NED/FRD happens once,
in the ``from_ned`` / ``to_ned`` helpers, at the edge of each program.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from quadpath_interfaces.frames import body_to_world, flip, flip_euler, flip_xy, flip_yaw, flip_z, rotation_matrix


class VehicleState(NamedTuple):
    """Rigid-body state, paper frames, SI units.  ``t`` is simulated time in seconds."""

    t: float
    x: float
    y: float
    z: float
    u: float  # body velocity
    v: float
    w: float
    p: float  # body rates
    q: float
    r: float
    phi: float  # ZYX Euler angles
    theta: float
    psi: float

    @classmethod
    def from_ned(cls, t, position_ned, velocity_frd, rates_frd, euler_ned) -> VehicleState:
        """Build from MAVLink conventions: NED position, FRD body velocity and rates, NED Euler."""
        x, y, z = flip(*position_ned)
        u, v, w = flip(*velocity_frd)
        p, q, r = flip(*rates_frd)
        phi, theta, psi = flip_euler(*euler_ned)
        return cls(t, x, y, z, u, v, w, p, q, r, phi, theta, psi)

    @property
    def position(self) -> tuple[float, float, float]:
        return self.x, self.y, self.z

    def rotation(self):
        """R (body -> world) as row tuples, eq. (2)."""
        return rotation_matrix(self.phi, self.theta, self.psi)

    def world_velocity(self) -> tuple[float, float, float]:
        """ṗ = R v, eq. (2)."""
        return body_to_world(self.rotation(), (self.u, self.v, self.w))

    def speed(self) -> float:
        return math.sqrt(self.u * self.u + self.v * self.v + self.w * self.w)

    def is_finite(self) -> bool:
        return all(math.isfinite(value) for value in self)


class VelocityAltitudeYaw(NamedTuple):
    """The geometric followers' output (Algorithms 3–4): body-x/y velocity, altitude, yaw.

    ``u``, ``v`` in m/s along body x (forward) and body y (left), ``z`` altitude in m (up), ``yaw`` ψ in
    rad (paper frame, unwrapped).  On the wire this is SET_POSITION_TARGET_LOCAL_NED in BODY_NED with
    type_mask 2531 (vx, vy, z, yaw)."""

    u: float
    v: float
    z: float
    yaw: float

    def to_ned(self) -> tuple[float, float, float, float]:
        """(vx_forward, vy_right, z_down, yaw_ned)."""
        return (*flip_xy(self.u, self.v), flip_z(self.z), flip_yaw(self.yaw))


class PositionYaw(NamedTuple):
    """Hold a position (paper world frame) and yaw; used before and after path following."""

    x: float
    y: float
    z: float
    yaw: float

    def to_ned(self) -> tuple[float, float, float, float]:
        n, e, d = flip(self.x, self.y, self.z)
        return n, e, d, flip_yaw(self.yaw)


class ThrustTorque(NamedTuple):
    """Integrated guidance-and-control output (Algorithms 1–2): total thrust T in N along body z
    (up) and body torques τφ, τθ, τψ in N m, paper body frame."""

    thrust: float
    tau_phi: float
    tau_theta: float
    tau_psi: float

    def to_frd(self) -> tuple[float, float, float, float]:
        """(thrust, τ_roll, τ_pitch, τ_yaw) with torques about FRD axes; thrust stays a magnitude."""
        return (self.thrust, *flip(self.tau_phi, self.tau_theta, self.tau_psi))
