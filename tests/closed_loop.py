"""In-process closed loops for unit-level tests: the plant of sitl.dynamics driven directly by a
follower, without MAVLink, so a follower's algorithm can be checked apart from the link.

The integration tests start the real processes; these loops only show that an algorithm flies on
the same plant with the same rates (physics 1 kHz, control held for 1/rate s)."""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from autopilot.cascade import CascadeTarget, Table3Cascade
from autopilot.estimator import GroundTruthEstimator
from autopilot.mixer import ThrustTorqueAllocator
from autopilot.params import ParamStore, flight_params, load_gains
from quadpath_interfaces.airframe import Airframe, load_airframe
from quadpath_interfaces.frames import euler_to_quaternion, flip, flip_euler
from quadpath_interfaces.records import ThrustTorque, VehicleState
from sitl.dynamics import Quadrotor


def vehicle_state(quad: Quadrotor, t: float) -> VehicleState:
    b = quad.body
    return VehicleState(t, b.x, b.y, b.z, b.u, b.v, b.w, b.p, b.q, b.r, b.phi, b.theta, b.psi)


@dataclass
class ClosedLoopRun:
    t: np.ndarray
    position: np.ndarray  # (n, 3), paper world frame
    euler: np.ndarray  # (n, 3)
    gamma: np.ndarray  # follower progress
    motor_percent: np.ndarray  # (n, 4)
    extra: dict = field(default_factory=dict)


def fly_thrust_torque(follower, initial: dict, duration_s: float, rate_hz: float = 250.0,
                      airframe: Airframe | None = None, dt: float = 0.001) -> ClosedLoopRun:
    """Fly a thrust-torque follower: ThrustTorque -> inverse eq. (7) -> motor % -> plant.

    ``initial`` goes to ``Quadrotor.place`` (x, y, z, psi, ... , rpm); hover rpm by default."""
    af = airframe or load_airframe()
    quad = Quadrotor(af, dt)
    quad.place(**initial)
    alloc = ThrustTorqueAllocator(af)
    per_tick = int(round(1.0 / (rate_hz * dt)))
    ticks = int(round(duration_s * rate_hz))
    t_log, p_log, e_log, g_log, m_log = [], [], [], [], []
    t = 0.0
    follower.reset(vehicle_state(quad, t))
    for k in range(ticks):
        t = k * per_tick * dt
        state = vehicle_state(quad, t)
        sp = follower.update(state)
        assert isinstance(sp, ThrustTorque)
        quad.motors.command(alloc.percent(*sp))
        t_log.append(t)
        p_log.append(state.position)
        e_log.append((state.phi, state.theta, state.psi))
        g_log.append(follower.gamma)
        m_log.append(quad.motors.command_percent)
        for _ in range(per_tick):
            quad.step()
    return ClosedLoopRun(np.array(t_log), np.array(p_log), np.array(e_log), np.array(g_log), np.array(m_log))


def odometry_of(quad: Quadrotor, t_us: int) -> SimpleNamespace:
    """What the simulator's ODOMETRY says about the plant (NED / FRD)."""
    b = quad.body
    q = euler_to_quaternion(*flip_euler(b.phi, b.theta, b.psi))
    (x, y, z), (vx, vy, vz), (p, qq, r) = flip(b.x, b.y, b.z), flip(b.u, b.v, b.w), flip(b.p, b.q, b.r)
    return SimpleNamespace(time_usec=t_us, x=x, y=y, z=z, q=list(q), vx=vx, vy=vy, vz=vz,
                           rollspeed=p, pitchspeed=qq, yawspeed=r)


def default_params(airframe: Airframe) -> ParamStore:
    return ParamStore(load_gains() + flight_params(airframe.hover_percent, 1))


def fly_cascade(target, initial: dict, duration_s: float, rate_hz: float = 250.0, airframe: Airframe | None = None,
                params: ParamStore | None = None, dt: float = 0.001) -> ClosedLoopRun:
    """The Table 3 cascade on the plant, fed by the autopilot's own estimator (no MAVLink).

    ``target`` is a CascadeTarget or a function t -> CascadeTarget."""
    af = airframe or load_airframe()
    quad = Quadrotor(af, dt)
    quad.place(**initial)
    cascade = Table3Cascade(params or default_params(af), af)
    est = GroundTruthEstimator(af.gravity)
    per_tick = int(round(1.0 / (rate_hz * dt)))
    logs = {"t": [], "p": [], "e": [], "m": [], "u": [], "theta_cmd": []}
    for k in range(int(round(duration_s * rate_hz))):
        t = k * per_tick * dt
        est.on_odometry(odometry_of(quad, int(round(t * 1e6))))
        est.on_accel(*flip(*quad.specific_force()))
        e = est.update(t)
        tgt = target(t) if callable(target) else target
        quad.motors.command(cascade.update(e, tgt, per_tick * dt))
        b = quad.body
        logs["t"].append(t)
        logs["p"].append((b.x, b.y, b.z))
        logs["e"].append((b.phi, b.theta, b.psi))
        logs["m"].append(quad.motors.command_percent)
        logs["u"].append((b.u, b.v, b.w))
        logs["theta_cmd"].append((cascade.last.phi_cmd, cascade.last.theta_cmd))
        for _ in range(per_tick):
            quad.step()
    return ClosedLoopRun(np.array(logs["t"]), np.array(logs["p"]), np.array(logs["e"]), np.zeros(len(logs["t"])),
                         np.array(logs["m"]), {"velocity_body": np.array(logs["u"]),
                                               "tilt_cmd": np.array(logs["theta_cmd"])})


__all__ = ["CascadeTarget", "ClosedLoopRun", "fly_cascade", "fly_thrust_torque", "vehicle_state"]
