"""The quadrotor of the survey §4.1, eqs. (1)–(7), integrated with fixed-step RK4.

Frames are the paper's: world z up, body x forward / y left / z up, ZYX Euler angles.  The twelve
states are body velocity (u, v, w), world position (x, y, z), body rates (p, q, r) and Euler angles
(φ, θ, ψ).  Motor speeds follow sitl.motors (exact first-order lag); their squares make thrust and
torque through eq. (7), and the rotor momentum gives the gyroscopic torque of eq. (6).

Plain float math on purpose: one derivative costs a few microseconds this way, ~27× less than with
small numpy arrays, and the simulator runs 1000 steps per simulated second.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadpath_interfaces.airframe import Airframe
from sitl.motors import MotorSet

RPM_TO_RAD_S = math.pi / 30.0  # the π/30 of eq. (6)


@dataclass
class RigidBodyState:
    """Paper frames; the order of ``as_tuple`` is the integrator's state vector."""

    u: float = 0.0
    v: float = 0.0
    w: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    p: float = 0.0
    q: float = 0.0
    r: float = 0.0
    phi: float = 0.0
    theta: float = 0.0
    psi: float = 0.0

    def as_tuple(self) -> tuple[float, ...]:
        return (self.u, self.v, self.w, self.x, self.y, self.z,
                self.p, self.q, self.r, self.phi, self.theta, self.psi)

    def set(self, values) -> None:
        (self.u, self.v, self.w, self.x, self.y, self.z,
         self.p, self.q, self.r, self.phi, self.theta, self.psi) = values


#: s over which the accelerometer reports a touchdown's stop: one sample of the 250 Hz HIL sensors
CONTACT_SAMPLE_S = 0.004


def _state_rates(u, v, w, p, q, r, phi, theta, psi, wrench, c):
    """``Quadrotor.derivatives`` on loose floats (the position does not enter): the same operations
    in the same order, for ``Quadrotor.step``."""
    thrust, tx, ty, tz, gyro = wrench
    m, g, jx, jy, jz, dx, dy, dz, fwx, fwy, fwz = c
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cs, ss = math.cos(psi), math.sin(psi)
    r00, r01, r02 = cs * ct, cs * st * sf - ss * cf, cs * st * cf + ss * sf
    r10, r11, r12 = ss * ct, ss * st * sf + cs * cf, ss * st * cf - cs * sf
    r20, r21, r22 = -st, ct * sf, ct * cf
    ax = (-dx * u + r00 * fwx + r10 * fwy + r20 * fwz) / m - g * r20
    ay = (-dy * v + r01 * fwx + r11 * fwy + r21 * fwz) / m - g * r21
    az = (thrust - dz * w + r02 * fwx + r12 * fwy + r22 * fwz) / m - g * r22
    sq_cr = sf * q + cf * r
    return (ax - (q * w - r * v), ay - (r * u - p * w), az - (p * v - q * u),
            r00 * u + r01 * v + r02 * w, r10 * u + r11 * v + r12 * w, r20 * u + r21 * v + r22 * w,
            (tx + gyro * q + (jy - jz) * q * r) / jx, (ty - gyro * p + (jz - jx) * p * r) / jy,
            (tz + (jx - jy) * p * q) / jz,
            p + st / ct * sq_cr, cf * q - sf * r, sq_cr / ct)


class Quadrotor:
    """The vehicle: rigid body + motors + ground contact, advanced in steps of ``dt`` seconds."""

    def __init__(self, airframe: Airframe, dt: float = 0.001):
        self.airframe = airframe
        self.dt = dt
        self.body = RigidBodyState()
        self.motors = MotorSet(airframe, dt)
        self.on_ground = True
        self._contact_accel, self._contact_steps = 0.0, 0  # the touchdown's deceleration, while it lasts
        self.wind_force = (0.0, 0.0, 0.0)  # N, world frame, set by the wind model
        self._alloc = airframe.allocation
        self._spin = airframe.spin_signs
        # Gyroscopic torque: Quad-Sim's −ω × h (physical) or the sign printed in eq. (6).
        self._gyro = airframe.rotor_inertia * RPM_TO_RAD_S * (-1.0 if airframe.gyroscopic_sign == "physical" else 1.0)

    # --- set-up ---------------------------------------------------------------------------------
    def place(self, x=0.0, y=0.0, z=0.0, psi=0.0, phi=0.0, theta=0.0, velocity_body=(0.0, 0.0, 0.0),
              rates=(0.0, 0.0, 0.0), rpm=None) -> None:
        """Put the vehicle at a state (paper frames).  At z ≤ 0 it stands on the ground."""
        u, v, w = velocity_body
        p, q, r = rates
        self.on_ground = z <= 0.0 and w <= 0.0
        if self.on_ground:
            z, u, v, w, p, q, r, phi, theta = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        self.body.set((u, v, w, x, y, z, p, q, r, phi, theta, psi))
        hover = self.airframe.hover_rpm
        speeds = [hover] * 4 if (rpm is None and not self.on_ground) else ([0.0] * 4 if rpm is None else rpm)
        self.motors.set_speeds(speeds)
        self.motors.target_rpm = list(self.motors.rpm)

    # --- forces ---------------------------------------------------------------------------------
    def wrench(self, rpm) -> tuple[float, float, float, float, float]:
        """Eq. (7) and the rotor momentum: (T, τφ, τθ, τψ, h/(p or q)) from four speeds in rpm."""
        w1, w2, w3, w4 = rpm
        s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
        a = self._alloc
        sp = self._spin
        return (
            a[0][0] * s1 + a[0][1] * s2 + a[0][2] * s3 + a[0][3] * s4,
            a[1][0] * s1 + a[1][1] * s2 + a[1][2] * s3 + a[1][3] * s4,
            a[2][0] * s1 + a[2][1] * s2 + a[2][2] * s3 + a[2][3] * s4,
            a[3][0] * s1 + a[3][1] * s2 + a[3][2] * s3 + a[3][3] * s4,
            self._gyro * (sp[0] * w1 + sp[1] * w2 + sp[2] * w3 + sp[3] * w4),
        )

    def derivatives(self, s, wrench):
        """ẋ for the 12 states (eqs. 1–4), given (T, τφ, τθ, τψ, gyro) from ``wrench``."""
        u, v, w, _, _, _, p, q, r, phi, theta, psi = s
        thrust, tx, ty, tz, gyro = wrench
        af = self.airframe
        m, g = af.mass, af.gravity
        jx, jy, jz = af.inertia
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cs, ss = math.cos(psi), math.sin(psi)
        # R = Rz(ψ) Ry(θ) Rx(φ), body -> world (eq. 2)
        r00, r01, r02 = cs * ct, cs * st * sf - ss * cf, cs * st * cf + ss * sf
        r10, r11, r12 = ss * ct, ss * st * sf + cs * cf, ss * st * cf - cs * sf
        r20, r21, r22 = -st, ct * sf, ct * cf
        fwx, fwy, fwz = self.wind_force
        dx, dy, dz = af.linear_drag
        # Eq. (1): specific force in body axes: thrust, drag, wind (world force rotated in), gravity.
        ax = (-dx * u + r00 * fwx + r10 * fwy + r20 * fwz) / m - g * r20
        ay = (-dy * v + r01 * fwx + r11 * fwy + r21 * fwz) / m - g * r21
        az = (thrust - dz * w + r02 * fwx + r12 * fwy + r22 * fwz) / m - g * r22
        du = ax - (q * w - r * v)
        dv = ay - (r * u - p * w)
        dw = az - (p * v - q * u)
        # Eq. (2)
        xd = r00 * u + r01 * v + r02 * w
        yd = r10 * u + r11 * v + r12 * w
        zd = r20 * u + r21 * v + r22 * w
        # Eqs. (3), (6): Euler's equations with the gyroscopic torque (q h, −p h) · sign.
        dp = (tx + gyro * q + (jy - jz) * q * r) / jx
        dq = (ty - gyro * p + (jz - jx) * p * r) / jy
        dr = (tz + (jx - jy) * p * q) / jz
        # Eq. (4): ZYX Euler kinematics
        sq_cr = sf * q + cf * r
        dphi = p + st / ct * sq_cr
        dtheta = cf * q - sf * r
        dpsi = sq_cr / ct
        return du, dv, dw, xd, yd, zd, dp, dq, dr, dphi, dtheta, dpsi

    # --- time -----------------------------------------------------------------------------------
    def step(self) -> None:
        """Advance one fixed step of ``dt`` (RK4 for the body, exact lag for the motors).

        The arithmetic of ``reference_step`` (``wrench`` and ``derivatives`` at the four RK4 stages)
        written out on local floats: no tuple per stage, no attribute look-up per derivative.  The
        operations and their order are the same, so are the bits (tests/test_dynamics.py), at about
        half the cost; the simulator takes 1000 of these per simulated second."""
        motors = self.motors
        a, b = motors.decay_half, motors.decay_full
        w1, w2, w3, w4 = motors.rpm
        t1, t2, t3, t4 = motors.target_rpm
        if self._contact_steps:
            self._contact_steps -= 1
        al = self._alloc
        a0, a1, a2, a3 = al
        sp0, sp1, sp2, sp3 = self._spin
        gy = self._gyro
        # eq. (7) at t (now)
        q1, q2, q3, q4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
        thrust0 = a0[0] * q1 + a0[1] * q2 + a0[2] * q3 + a0[3] * q4
        end = [t1 + (w1 - t1) * b, t2 + (w2 - t2) * b, t3 + (w3 - t3) * b, t4 + (w4 - t4) * b]
        if self.on_ground and not self._lifts_off(thrust0):
            motors.rpm = end
            return
        self.on_ground = False
        wrench0 = (thrust0, a1[0] * q1 + a1[1] * q2 + a1[2] * q3 + a1[3] * q4,
                   a2[0] * q1 + a2[1] * q2 + a2[2] * q3 + a2[3] * q4,
                   a3[0] * q1 + a3[1] * q2 + a3[2] * q3 + a3[3] * q4,
                   gy * (sp0 * w1 + sp1 * w2 + sp2 * w3 + sp3 * w4))
        # ... at t + h/2 and t + h, from the exact motor lag
        m1, m2, m3, m4 = t1 + (w1 - t1) * a, t2 + (w2 - t2) * a, t3 + (w3 - t3) * a, t4 + (w4 - t4) * a
        q1, q2, q3, q4 = m1 * m1, m2 * m2, m3 * m3, m4 * m4
        wrench_half = (a0[0] * q1 + a0[1] * q2 + a0[2] * q3 + a0[3] * q4,
                       a1[0] * q1 + a1[1] * q2 + a1[2] * q3 + a1[3] * q4,
                       a2[0] * q1 + a2[1] * q2 + a2[2] * q3 + a2[3] * q4,
                       a3[0] * q1 + a3[1] * q2 + a3[2] * q3 + a3[3] * q4,
                       gy * (sp0 * m1 + sp1 * m2 + sp2 * m3 + sp3 * m4))
        m1, m2, m3, m4 = end
        q1, q2, q3, q4 = m1 * m1, m2 * m2, m3 * m3, m4 * m4
        wrench_end = (a0[0] * q1 + a0[1] * q2 + a0[2] * q3 + a0[3] * q4,
                      a1[0] * q1 + a1[1] * q2 + a1[2] * q3 + a1[3] * q4,
                      a2[0] * q1 + a2[1] * q2 + a2[2] * q3 + a2[3] * q4,
                      a3[0] * q1 + a3[1] * q2 + a3[2] * q3 + a3[3] * q4,
                      gy * (sp0 * m1 + sp1 * m2 + sp2 * m3 + sp3 * m4))
        h = self.dt
        hh = 0.5 * h
        body = self.body
        u, v, w, x, y, z = body.u, body.v, body.w, body.x, body.y, body.z
        p, q, r, phi, theta, psi = body.p, body.q, body.r, body.phi, body.theta, body.psi
        c = self._constants()
        f = _state_rates
        # the four stages (positions do not enter the rates, so only the others are staged)
        du1, dv1, dw1, dx1, dy1, dz1, dp1, dq1, dr1, da1, db1, dc1 = f(u, v, w, p, q, r, phi, theta, psi, wrench0, c)
        du2, dv2, dw2, dx2, dy2, dz2, dp2, dq2, dr2, da2, db2, dc2 = f(
            u + hh * du1, v + hh * dv1, w + hh * dw1, p + hh * dp1, q + hh * dq1, r + hh * dr1,
            phi + hh * da1, theta + hh * db1, psi + hh * dc1, wrench_half, c)
        du3, dv3, dw3, dx3, dy3, dz3, dp3, dq3, dr3, da3, db3, dc3 = f(
            u + hh * du2, v + hh * dv2, w + hh * dw2, p + hh * dp2, q + hh * dq2, r + hh * dr2,
            phi + hh * da2, theta + hh * db2, psi + hh * dc2, wrench_half, c)
        du4, dv4, dw4, dx4, dy4, dz4, dp4, dq4, dr4, da4, db4, dc4 = f(
            u + h * du3, v + h * dv3, w + h * dw3, p + h * dp3, q + h * dq3, r + h * dr3,
            phi + h * da3, theta + h * db3, psi + h * dc3, wrench_end, c)
        h6 = h / 6.0
        s1 = (u + h6 * (du1 + 2.0 * du2 + 2.0 * du3 + du4), v + h6 * (dv1 + 2.0 * dv2 + 2.0 * dv3 + dv4),
              w + h6 * (dw1 + 2.0 * dw2 + 2.0 * dw3 + dw4), x + h6 * (dx1 + 2.0 * dx2 + 2.0 * dx3 + dx4),
              y + h6 * (dy1 + 2.0 * dy2 + 2.0 * dy3 + dy4), z + h6 * (dz1 + 2.0 * dz2 + 2.0 * dz3 + dz4),
              p + h6 * (dp1 + 2.0 * dp2 + 2.0 * dp3 + dp4), q + h6 * (dq1 + 2.0 * dq2 + 2.0 * dq3 + dq4),
              r + h6 * (dr1 + 2.0 * dr2 + 2.0 * dr3 + dr4), phi + h6 * (da1 + 2.0 * da2 + 2.0 * da3 + da4),
              theta + h6 * (db1 + 2.0 * db2 + 2.0 * db3 + db4), psi + h6 * (dc1 + 2.0 * dc2 + 2.0 * dc3 + dc4))
        motors.rpm = end
        if s1[5] <= 0.0 and dz4 <= 0.0:  # touchdown: ground contact holds the vehicle, level
            self._touch_down(s1, h)
            return
        body.set(s1)

    def _constants(self) -> tuple:
        """What ``_state_rates`` needs besides the state: the airframe's numbers and the wind's force."""
        af = self.airframe
        jx, jy, jz = af.inertia
        dx, dy, dz = af.linear_drag
        fwx, fwy, fwz = self.wind_force
        return af.mass, af.gravity, jx, jy, jz, dx, dy, dz, fwx, fwy, fwz

    def reference_step(self) -> None:
        """``step`` as the equations read: ``wrench`` and ``derivatives`` on state tuples (the
        readable form, kept to check ``step`` against)."""
        now, half, end = self.motors.stage_speeds()
        if self._contact_steps:
            self._contact_steps -= 1
        w_now, w_half, w_end = self.wrench(now), self.wrench(half), self.wrench(end)
        if self.on_ground and not self._lifts_off(w_now[0]):
            self.motors.rpm = end
            return
        self.on_ground = False
        h = self.dt
        s0 = self.body.as_tuple()
        f = self.derivatives
        k1 = f(s0, w_now)
        k2 = f(tuple(a + 0.5 * h * b for a, b in zip(s0, k1)), w_half)
        k3 = f(tuple(a + 0.5 * h * b for a, b in zip(s0, k2)), w_half)
        k4 = f(tuple(a + h * b for a, b in zip(s0, k3)), w_end)
        h6 = h / 6.0
        s1 = tuple(a + h6 * (b1 + 2.0 * b2 + 2.0 * b3 + b4) for a, b1, b2, b3, b4 in zip(s0, k1, k2, k3, k4))
        self.motors.rpm = end
        if s1[5] <= 0.0 and k4[5] <= 0.0:
            self._touch_down(s1, h)
            return
        self.body.set(s1)

    def _touch_down(self, s1, h: float) -> None:
        """Ground contact holds the vehicle, level.  The contact stops the descent: the accelerometer
        feels it (body z up, level) as a real one feels the impact, spread over one sensor sample, so
        an estimator integrating it sees the stop."""
        self.on_ground = True
        self._contact_accel = -s1[2] / CONTACT_SAMPLE_S
        self._contact_steps = max(round(CONTACT_SAMPLE_S / h), 1)
        self.body.set((0.0, 0.0, 0.0, s1[3], s1[4], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, s1[11]))

    def _lifts_off(self, thrust: float) -> bool:
        """On the ground the vehicle stays until the upward force exceeds its weight."""
        b = self.body
        vertical_thrust = thrust * math.cos(b.phi) * math.cos(b.theta)
        return vertical_thrust + self.wind_force[2] > self.airframe.weight

    # --- outputs --------------------------------------------------------------------------------
    def specific_force(self) -> tuple[float, float, float]:
        """What an accelerometer measures, paper body frame: (non-gravitational force) / m.

        On the ground the contact force balances gravity, so it reads −g in body axes."""
        return self.outputs()[0]

    def outputs(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """(specific force in body axes, velocity in world axes), paper frames, from one evaluation
        of the derivatives: the sensors and the truth log need both every HIL step."""
        b = self.body
        d = _state_rates(b.u, b.v, b.w, b.p, b.q, b.r, b.phi, b.theta, b.psi, self.wrench(self.motors.rpm),
                         self._constants())  # = derivatives(), as in step()
        g = self.airframe.gravity
        st, ct = math.sin(b.theta), math.cos(b.theta)
        sf, cf = math.sin(b.phi), math.cos(b.phi)
        if self.on_ground:
            contact = self._contact_accel if self._contact_steps else 0.0
            return (-g * st, g * ct * sf, g * ct * cf + contact), d[3:6]
        # a_body = v̇ + ω × v ; specific force = a_body − g^B, g^B = (g sθ, −g cθ sφ, −g cθ cφ)
        ax = d[0] + (b.q * b.w - b.r * b.v)
        ay = d[1] + (b.r * b.u - b.p * b.w)
        az = d[2] + (b.p * b.v - b.q * b.u)
        return (ax - g * st, ay + g * ct * sf, az + g * ct * cf), d[3:6]

    def world_velocity(self) -> tuple[float, float, float]:
        b = self.body
        return self.derivatives(b.as_tuple(), (0.0, 0.0, 0.0, 0.0, 0.0))[3:6]
