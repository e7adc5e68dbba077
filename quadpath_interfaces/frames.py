"""Frames and rotations shared by every program (DESIGN §2).

On the wire everything is MAVLink: world NED (origin = home) and body FRD.  The paper and Quad-Sim
work in a world frame with z up and a body frame x forward, y left, z up.  The two are related by a
180° rotation about x, ``(x, y, z) -> (x, -y, -z)``, which applies alike to positions, velocities,
body rates and torques.  For ZYX Euler angles it reads ``(φ, θ, ψ) -> (φ, -θ, -ψ)``.

Every conversion between the two lives here, so each program converts once, at its MAVLink boundary.
Plain float math: these run in control loops where numpy's per-call overhead dominates.
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi


def wrap_pi(angle: float) -> float:
    """Wrap an angle to [-π, π)."""
    return (angle + math.pi) % TWO_PI - math.pi


def unwrap_near(angle: float, reference: float) -> float:
    """The angle equivalent to ``angle`` that lies within π of ``reference``.

    Used for the followers' rule |ψ_ref − ψ| ≤ π (Algorithms 2–4)."""
    return reference + wrap_pi(angle - reference)


def flip(x: float, y: float, z: float) -> tuple[float, float, float]:
    """The 180° rotation about x: NED <-> paper world frame, FRD <-> paper body frame.

    It is its own inverse."""
    return x, -y, -z


def flip_xy(x: float, y: float) -> tuple[float, float]:
    """The horizontal part of ``flip``: (north, east) <-> paper (x, y), (forward, right) <-> (forward, left)."""
    return x, -y


def flip_z(z: float) -> float:
    """The vertical part of ``flip``: a down component (position, velocity) <-> an up one."""
    return -z


def flip_yaw(yaw: float) -> float:
    """A heading, yaw rate or yaw torque, NED/FRD <-> paper frames (its own inverse)."""
    return -yaw


def flip_euler(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """ZYX Euler angles NED/FRD <-> paper frames (its own inverse)."""
    return roll, -pitch, -yaw


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles -> unit quaternion (w, x, y, z), body-to-world, MAVLink order."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def quaternion_to_euler(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """Unit quaternion (w, x, y, z) -> ZYX Euler angles (roll, pitch, yaw)."""
    sinp = 2.0 * (w * y - z * x)
    sinp = min(max(sinp, -1.0), 1.0)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, math.asin(sinp), yaw


def rotation_matrix(roll: float, pitch: float, yaw: float) -> tuple[tuple[float, float, float], ...]:
    """R = Rz(ψ) Ry(θ) Rx(φ), body -> world (paper eq. 2), as three row tuples."""
    cf, sf = math.cos(roll), math.sin(roll)
    ct, st = math.cos(pitch), math.sin(pitch)
    cs, ss = math.cos(yaw), math.sin(yaw)
    return (
        (cs * ct, cs * st * sf - ss * cf, cs * st * cf + ss * sf),
        (ss * ct, ss * st * sf + cs * cf, ss * st * cf - cs * sf),
        (-st, ct * sf, ct * cf),
    )


def body_to_world(rot, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """R v for a row-tuple rotation matrix."""
    a, b, c = v
    r0, r1, r2 = rot
    return (
        r0[0] * a + r0[1] * b + r0[2] * c,
        r1[0] * a + r1[1] * b + r1[2] * c,
        r2[0] * a + r2[1] * b + r2[2] * c,
    )


def world_to_body(rot, v: tuple[float, float, float]) -> tuple[float, float, float]:
    """Rᵀ v for a row-tuple rotation matrix."""
    a, b, c = v
    r0, r1, r2 = rot
    return (
        r0[0] * a + r1[0] * b + r2[0] * c,
        r0[1] * a + r1[1] * b + r2[1] * c,
        r0[2] * a + r1[2] * b + r2[2] * c,
    )
