"""Offboard setpoints as the autopilot accepts them (DESIGN §6, compat facts §4–5), decoded once
into the paper's frames.

SET_POSITION_TARGET_LOCAL_NED, frames LOCAL_NED and BODY_NED, PX4's type_mask (a set bit = ignore):
position, velocity, position + velocity, each with yaw or yaw rate, and velocity-x,y + altitude + yaw
(type_mask 2531, the geometric followers' u_ref, v_ref, z_ref, ψ_ref).  In BODY_NED, as MAVLink
defines it, positions are local NED and velocities are body axes, relative to the current heading:
they follow the nose every control tick (PX4 turns them into NED once, on receipt; at setpoint rates of
20 Hz and more the difference is a fraction of a degree of heading).  A NaN component counts as
ignored; acceleration or force targets are refused.

SET_ACTUATOR_CONTROL_TARGET group 0: controls[0..2] = τ_roll, τ_pitch, τ_yaw (FRD) over the airframe's
largest torques, controls[3] = thrust over the largest thrust; NaN means 0 (as MAVSDK sends them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from quadpath_interfaces.actuator_controls import from_controls
from quadpath_interfaces.airframe import Airframe
from quadpath_interfaces.frames import flip_xy, flip_yaw, flip_z
from quadpath_interfaces.mavlink import mavlink
from quadpath_interfaces.records import ThrustTorque

IGNORE_X, IGNORE_Y, IGNORE_Z = 1, 2, 4
IGNORE_VX, IGNORE_VY, IGNORE_VZ = 8, 16, 32
IGNORE_ACCEL = 64 | 128 | 256
FORCE_SET = 512
IGNORE_YAW, IGNORE_YAW_RATE = 1024, 2048

MAX_POSITION_M = 1e5
MAX_SPEED_MPS = 50.0
MAX_YAW_RATE = 10.0  # rad/s


class SetpointRejected(ValueError):
    """Why a setpoint message was dropped (counted, and told to the pilot once)."""


class VelocityFrame(str, Enum):
    """Axes of a setpoint's horizontal velocity: world (LOCAL_NED) or body (BODY_NED, follows the nose)."""

    WORLD = "world"
    BODY = "body"


@dataclass(frozen=True)
class MotionSetpoint:
    """A decoded SET_POSITION_TARGET_LOCAL_NED, paper frames; None = not commanded."""

    position_xy: tuple[float, float] | None = None
    velocity_xy: tuple[float, float] | None = None
    velocity_frame: VelocityFrame = VelocityFrame.WORLD
    altitude: float | None = None
    climb_rate: float | None = None
    yaw: float | None = None
    yaw_rate: float | None = None


def _used(mask: int, bit: int, value: float) -> bool:
    if mask & bit:
        return False
    if math.isnan(value):  # ignored
        return False
    if math.isinf(value):
        raise SetpointRejected("infinite value")
    return True


def decode_position_target(msg) -> MotionSetpoint:
    frame, mask = msg.coordinate_frame, msg.type_mask
    if frame not in (mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_NED):
        raise SetpointRejected(f"frame {frame} unsupported (LOCAL_NED or BODY_NED)")
    if (mask & IGNORE_ACCEL) != IGNORE_ACCEL or mask & FORCE_SET:
        raise SetpointRejected("acceleration/force setpoints unsupported")
    pos = (_used(mask, IGNORE_X, msg.x), _used(mask, IGNORE_Y, msg.y))
    vel = (_used(mask, IGNORE_VX, msg.vx), _used(mask, IGNORE_VY, msg.vy))
    if pos[0] != pos[1] or vel[0] != vel[1]:
        raise SetpointRejected("x and y must be commanded together")
    has_z, has_vz = _used(mask, IGNORE_Z, msg.z), _used(mask, IGNORE_VZ, msg.vz)
    has_yaw, has_rate = _used(mask, IGNORE_YAW, msg.yaw), _used(mask, IGNORE_YAW_RATE, msg.yaw_rate)
    if not (pos[0] or vel[0] or has_z or has_vz or has_yaw or has_rate):
        raise SetpointRejected("nothing commanded")
    for value in (msg.x, msg.y, msg.z):
        if abs(value) > MAX_POSITION_M:
            raise SetpointRejected("position out of range")
    for value in (msg.vx, msg.vy, msg.vz):
        if abs(value) > MAX_SPEED_MPS:
            raise SetpointRejected("velocity out of range")
    if has_rate and abs(msg.yaw_rate) > MAX_YAW_RATE:
        raise SetpointRejected("yaw rate out of range")
    return MotionSetpoint(  # NED/FRD -> paper frames
        position_xy=flip_xy(msg.x, msg.y) if pos[0] else None,
        velocity_xy=flip_xy(msg.vx, msg.vy) if vel[0] else None,
        velocity_frame=VelocityFrame.BODY if frame == mavlink.MAV_FRAME_BODY_NED else VelocityFrame.WORLD,
        altitude=flip_z(msg.z) if has_z else None,
        climb_rate=flip_z(msg.vz) if has_vz else None,
        yaw=flip_yaw(msg.yaw) if has_yaw else None,
        yaw_rate=flip_yaw(msg.yaw_rate) if has_rate else None,
    )


def decode_actuator_target(msg, airframe: Airframe) -> ThrustTorque:
    if msg.group_mlx != 0:
        raise SetpointRejected(f"actuator group {msg.group_mlx} unsupported (0)")
    controls = []
    for value in msg.controls[:4]:
        if math.isnan(value):
            value = 0.0
        if math.isinf(value):
            raise SetpointRejected("infinite actuator control")
        controls.append(value)
    return from_controls(controls, airframe)
