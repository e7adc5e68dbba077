"""The vehicle model (paper §4.1, eqs. 1–7, Table 5, Quad-Sim motors) against hand-derived numbers."""

import math

import numpy as np
import pytest

from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, load_airframe
from quadpath_interfaces.frames import flip, flip_euler
from sitl.dynamics import Quadrotor
from sitl.motors import MotorSet
from sitl.wind import PaperWind

AF = load_airframe(DEFAULT_AIRFRAME)
G = 9.81


def hovering(z=3.0, **kw) -> Quadrotor:
    q = Quadrotor(AF)
    q.place(z=z, **kw)
    return q


def test_hover_numbers_from_the_airframe():
    # sqrt(m g / 4 cT) = sqrt(1.023 * 9.81 / (4 * 1.4865e-7)); (rpm - 976.2) / 80.584
    assert AF.hover_rpm == pytest.approx(4108.28, abs=0.01)
    assert AF.hover_percent == pytest.approx(38.867, abs=0.001)


def test_hover_holds_altitude_at_4108_rpm():
    q = hovering()
    q.motors.command([AF.hover_percent] * 4)  # 38.87 % -> 4108 rpm steady
    for _ in range(5000):
        q.step()
    b = q.body
    assert b.z == pytest.approx(3.0, abs=1e-9)
    assert abs(b.w) < 1e-9 and abs(b.p) + abs(b.q) + abs(b.r) < 1e-12
    assert q.motors.rpm[0] == pytest.approx(4108.28, abs=0.01)


def test_thrust_to_weight_at_full_throttle():
    # 4 * cT * (80.584 * 100 + 976.2)^2 / (m g) = 4.84
    q = hovering()
    thrust = q.wrench([AF.max_rpm] * 4)[0]
    assert AF.max_rpm == pytest.approx(9034.6)
    assert thrust / (AF.mass * G) == pytest.approx(4.836, abs=0.001)


def test_motor_map_cutoff_and_clip():
    assert AF.steady_rpm(4.99) == 0.0
    assert AF.steady_rpm(5.0) == pytest.approx(80.584 * 5 + 976.2)
    assert AF.steady_rpm(250.0) == AF.max_rpm
    m = MotorSet(AF, 0.001)
    m.command([float("nan"), -3.0, 101.0, 50.0])
    assert m.command_percent == [0.0, 0.0, 100.0, 50.0]


def test_motor_lag_reaches_63_percent_after_one_time_constant():
    q = hovering()
    q.motors.set_speeds([0.0] * 4)
    q.motors.command([100.0] * 4)
    for _ in range(76):  # 76 ms = τ
        q.motors.rpm = q.motors.stage_speeds()[2]
    assert q.motors.rpm[0] / AF.max_rpm == pytest.approx(1.0 - math.exp(-1.0), abs=1e-12)  # 0.632


@pytest.mark.parametrize("motor, axis, sign", [
    (1, "tau_phi", +1),   # motor 2 (left) faster: + roll about x (right wing down), eq. (7) row 2
    (3, "tau_phi", -1),   # motor 4 (right) faster
    (2, "tau_theta", +1),  # motor 3 (rear) faster: + pitch about y-left = nose down
    (0, "tau_theta", -1),  # motor 1 (front) faster
    (1, "tau_psi", +1),   # motors 2, 4 spin CW: their reaction turns the body CCW (+z up)
    (0, "tau_psi", -1),
])
def test_torque_signs_of_eq7_in_the_paper_frame(motor, axis, sign):
    q = hovering()
    rpm = [4000.0] * 4
    rpm[motor] = 4400.0
    thrust, tphi, ttheta, tpsi, _ = q.wrench(rpm)
    value = {"tau_phi": tphi, "tau_theta": ttheta, "tau_psi": tpsi}[axis]
    d, ct, cq = AF.arm_length, AF.thrust_coefficient, AF.torque_coefficient
    magnitude = (cq if axis == "tau_psi" else d * ct) * (4400.0**2 - 4000.0**2)
    assert value == pytest.approx(sign * magnitude, rel=1e-12)
    assert thrust == pytest.approx(ct * (3 * 4000.0**2 + 4400.0**2))


def test_torque_signs_in_the_ned_frd_frame():
    """The same torques seen in FRD: + roll stays + roll; nose-down is − pitch; CCW is − yaw."""
    q = hovering()
    for motor, expect in ((1, (+1, 0, 0)), (2, (0, -1, 0)), (1, (+1, 0, 0))):
        rpm = [4000.0] * 4
        rpm[motor] = 4400.0
        _, tphi, ttheta, tpsi, _ = q.wrench(rpm)
        frd = flip(tphi, ttheta, tpsi)
        for got, want in zip(frd[:2], expect[:2]):
            assert np.sign(round(got, 12)) == want
    # spinning the body with a + paper yaw torque turns NED yaw negative
    q = hovering()
    q.motors.set_speeds([4000.0, 4200.0, 4000.0, 4200.0])
    q.motors.command([AF.percent_for_rpm(w) for w in q.motors.rpm])
    for _ in range(200):
        q.step()
    _, _, yaw_ned = flip_euler(q.body.phi, q.body.theta, q.body.psi)
    assert q.body.psi > 0 and yaw_ned < 0


def test_free_fall_is_exact_for_rk4():
    q = hovering(z=100.0, rpm=[0.0] * 4)
    q.motors.command([0.0] * 4)
    for _ in range(2000):
        q.step()
    assert q.body.z == pytest.approx(100.0 - 0.5 * G * 2.0**2, abs=1e-9)
    assert q.world_velocity()[2] == pytest.approx(-G * 2.0, abs=1e-9)


def test_gyroscopic_torque_sign_is_minus_omega_cross_h():
    """Rotors 1, 3 (CCW) faster than 2, 4: rotor momentum h along +z.  Rolling at p > 0 the body
    feels −ω × h = (−q h, +p h, 0): a + pitch torque, J_m (π/30) p Ω_r = 3.967e-7 · p · Ω_r N m."""
    q = hovering(rates=(0.5, 0.0, 0.0))
    rpm = [4300.0, 4000.0, 4300.0, 4000.0]
    wrench = q.wrench(rpm)
    state = q.body.as_tuple()
    dq = q.derivatives(state, wrench)[7]
    jx, jy, jz = AF.inertia
    omega_r = 4300 - 4000 + 4300 - 4000
    expected = (AF.rotor_inertia * math.pi / 30 * 0.5 * omega_r + wrench[2] + (jz - jx) * 0.5 * 0.0) / jy
    assert dq == pytest.approx(expected, rel=1e-12)
    assert expected > 0
    printed = load_airframe(DEFAULT_AIRFRAME)
    object.__setattr__(printed, "gyroscopic_sign", "paper-eq6")
    assert Quadrotor(printed).derivatives(state, Quadrotor(printed).wrench(rpm))[7] < wrench[2] / jy


def test_rk4_at_1ms_agrees_with_half_a_millisecond():
    def run(dt):
        q = Quadrotor(AF, dt)
        q.place(z=5.0, rpm=[AF.hover_rpm] * 4)
        per_4ms = int(round(0.004 / dt))
        for k in range(500):  # 2 s of a changing command, held 4 ms at a time
            c = AF.hover_percent
            q.motors.command([c + 3 * math.sin(0.01 * k), c - 2 * math.sin(0.013 * k), c + 1.0, c - 1.5])
            for _ in range(per_4ms):
                q.step()
        return np.array(q.body.as_tuple())

    assert np.max(np.abs(run(0.001) - run(0.0005))) < 1e-7


def test_ground_contact_holds_until_thrust_exceeds_weight():
    q = Quadrotor(AF)
    q.place(z=0.0)
    assert q.on_ground
    q.motors.set_speeds([AF.hover_rpm * 0.99] * 4)
    q.motors.command([AF.percent_for_rpm(AF.hover_rpm * 0.99)] * 4)
    for _ in range(1000):
        q.step()
    assert q.on_ground and q.body.z == 0.0
    assert q.specific_force() == pytest.approx((0.0, 0.0, G))  # the ground holds it up: reads +g
    q.motors.command([AF.percent_for_rpm(AF.hover_rpm * 1.05)] * 4)
    for _ in range(1000):
        q.step()
    assert not q.on_ground and q.body.z > 0.01


def test_touchdown_stops_the_vehicle_on_the_ground():
    q = hovering(z=0.5, rpm=[0.0] * 4)
    q.motors.command([0.0] * 4)
    for _ in range(1000):
        q.step()
    assert q.on_ground and q.body.z == 0.0 and q.world_velocity() == (0.0, 0.0, 0.0)


def test_specific_force_in_hover_reads_minus_g_in_frd():
    q = hovering()
    assert flip(*q.specific_force()) == pytest.approx((0.0, 0.0, -G), abs=1e-12)


def test_paper_wind_is_bounded_and_reproducible_by_seed():
    a, b, c = PaperWind(7), PaperWind(7), PaperWind(8)
    samples = [a.force(t) for t in np.arange(0.0, 300.0, 0.5)]
    assert samples == [b.force(t) for t in np.arange(0.0, 300.0, 0.5)]
    assert samples != [c.force(t) for t in np.arange(0.0, 300.0, 0.5)]
    for n, e, d in samples:
        magnitude = math.hypot(n, e)
        assert 0.0 <= magnitude <= 1.0 and d == 0.0
        if magnitude > 1e-9:
            assert math.pi / 8 - 1e-12 <= math.atan2(e, n) <= 3 * math.pi / 8 + 1e-12  # north-east
    # constant within a 10 s period, redrawn at the next
    assert a.force(10.0) == a.force(19.99) and a.force(10.0) != a.force(20.0)


def test_wind_force_pushes_the_vehicle_along_its_direction():
    q = hovering()
    q.motors.command([AF.hover_percent] * 4)
    q.wind_force = flip(1.0, 0.0, 0.0)  # 1 N toward north (paper world frame)
    for _ in range(1000):
        q.step()
    assert q.body.x == pytest.approx(0.5 * (1.0 / AF.mass) * 1.0**2, rel=1e-6)  # x = F t² / 2m


def test_step_is_the_reference_step_bit_for_bit():
    # The written-out step must do the equations' arithmetic exactly: the same bits as the readable
    # reference_step through a lift-off, a wind gust on and off, asymmetric throttle and a touchdown.
    fast, slow = Quadrotor(AF), Quadrotor(AF)
    fast.place(z=0.0)
    slow.place(z=0.0)
    for i in range(4600):  # up to 1.2 s, down from 2.4 s, on the ground at about 4.4 s
        if i % 4 == 0:  # a HIL step: new commands and wind held for four physics steps
            climb = 6.0 if i < 1200 else (-15.0 if i > 2400 else 0.0)
            k = i // 4
            percent = [AF.hover_percent + climb + 0.7 * math.sin(0.05 * k + j) for j in range(4)]
            wind = (0.4 * math.sin(0.02 * k), -0.3, 0.1) if 800 < i < 2000 else (0.0, 0.0, 0.0)
            for q in (fast, slow):
                q.motors.command(percent)
                q.wind_force = wind
        fast.step()
        slow.reference_step()
        assert fast.body.as_tuple() == slow.body.as_tuple(), f"step {i}"
        assert fast.motors.rpm == slow.motors.rpm and fast.on_ground == slow.on_ground
        assert (fast._contact_steps, fast._contact_accel) == (slow._contact_steps, slow._contact_accel)
    assert slow.on_ground and slow.body.x != 0.0  # it did lift off, drift and touch down again
