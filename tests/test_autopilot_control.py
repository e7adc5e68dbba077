"""The Table 3 cascade and the mixers on the plant, in process (the MAVLink side is tested elsewhere)."""

import math

import numpy as np
import pytest

from autopilot.cascade import CascadeTarget, Horizontal
from autopilot.mixer import ThrustTorqueAllocator, mix_corrections
from autopilot.pid import PID
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, load_airframe
from sitl.dynamics import Quadrotor
from tests.closed_loop import fly_cascade

AF = load_airframe(DEFAULT_AIRFRAME)
HOVER = {"x": 0.0, "y": 0.0, "z": 3.0, "psi": 0.0}


def test_pid_derivative_on_measurement_and_clamped_integrator():
    pid = PID(2.0, 1.1, 1.2, 1.0)
    assert pid.update(0.5, 0.1, 0.004) == pytest.approx(2.0 * 0.5 - 1.2 * 0.1)  # integral still 0
    for _ in range(2000):
        pid.update(1.0, 0.0, 0.004)
    assert pid.integral == 1.0  # clamped at ±1 rad·s
    assert pid.update(0.0, 0.0, 0.004) == pytest.approx(1.1)


def test_hover_hold():
    run = fly_cascade(CascadeTarget(Horizontal.POSITION, 0.0, 0.0, 3.0, 0.0), HOVER, 10.0)
    assert np.max(np.abs(run.position - [0.0, 0.0, 3.0])) < 1e-6
    assert np.max(np.abs(run.motor_percent - AF.hover_percent)) < 1e-4


def test_velocity_step_response():
    """A 0.5 m/s forward step.  With an ideal attitude loop u̇ = g θ and θ = Kp e − Kd u̇ make a first
    order lag of τ = (1 + g Kd) / (g Kp) = 0.63 s; the real attitude loop and the motor lag add some
    overshoot.  The tilt command never exceeds 12°; without drag there is no steady error."""
    run = fly_cascade(CascadeTarget(Horizontal.VELOCITY_BODY, 0.5, 0.0, 3.0, 0.0), HOVER, 15.0)
    u = run.extra["velocity_body"][:, 0]
    t = run.t
    assert np.max(np.abs(run.extra["tilt_cmd"])) <= math.radians(12.0) + 1e-12
    assert 0.5 < np.max(u) < 0.5 * 1.25
    assert abs(u[-1] - 0.5) < 0.005
    rise = t[np.argmax(u > 0.45)]
    assert 0.5 < rise < 3.0
    assert np.max(np.abs(run.position[:, 2] - 3.0)) < 0.02
    assert np.all(np.abs(run.position[:, 1]) < 1e-4)  # only the gyroscopic coupling moves it sideways


def test_yaw_step_response():
    run = fly_cascade(CascadeTarget(Horizontal.POSITION, 0.0, 0.0, 3.0, math.radians(30.0)), HOVER, 20.0)
    psi = np.degrees(run.euler[:, 2])
    assert abs(psi[-1] - 30.0) < 0.5  # Ki 0.5: a slow integral tail
    # Kp 4, Kd 3.5 alone: ζ ≈ 0.57, 11 % overshoot; the integrator and the motor lag add more
    assert 30.0 * 1.05 < np.max(psi) < 30.0 * 1.3
    assert run.t[np.argmax(psi > 27.0)] < 6.0


def test_yaw_error_is_wrapped():
    """A reference 350° away is a 10° turn the other way."""
    run = fly_cascade(CascadeTarget(Horizontal.POSITION, 0.0, 0.0, 3.0, math.radians(-350.0)), HOVER, 10.0)
    assert math.degrees(run.euler[-1, 2]) == pytest.approx(10.0, abs=0.5)


def test_position_step_moves_in_the_world_frame_whatever_the_heading():
    start = dict(HOVER, psi=math.radians(90.0))  # facing +y
    run = fly_cascade(CascadeTarget(Horizontal.POSITION, 1.0, 0.0, 3.0, math.radians(90.0)), start, 25.0)
    assert run.position[-1, 0] == pytest.approx(1.0, abs=0.02)
    assert abs(run.position[-1, 1]) < 0.02


def test_plus_mixer_signs():
    m1, m2, m3, m4 = mix_corrections("+", 40.0, 1.0, 0.0, 0.0)  # + roll correction
    assert (m2, m4) == (41.0, 39.0) and m1 == m3 == 40.0
    m1, m2, m3, m4 = mix_corrections("+", 40.0, 0.0, 1.0, 0.0)  # + pitch (nose down): rear up
    assert (m1, m3) == (39.0, 41.0)
    m1, m2, m3, m4 = mix_corrections("+", 40.0, 0.0, 0.0, 1.0)  # + yaw: CW rotors 2, 4 up
    assert (m1, m2, m3, m4) == (39.0, 41.0, 39.0, 41.0)


@pytest.mark.parametrize("airframe", [DEFAULT_AIRFRAME, "quadsim-x"])
def test_mixer_inversion_recovers_thrust_and_torques(airframe):
    af = load_airframe(airframe)
    alloc = ThrustTorqueAllocator(af)
    q = Quadrotor(af)
    for wanted in [(af.weight, 0.0, 0.0, 0.0), (12.0, 0.05, -0.08, 0.01), (9.0, -0.3, 0.2, -0.05)]:
        percent = alloc.percent(*wanted)
        got = q.wrench([af.steady_rpm(p) for p in percent])[:4]
        assert got == pytest.approx(wanted, rel=1e-9, abs=1e-12)


def test_mixer_inversion_clips_what_the_motors_cannot_do():
    alloc = ThrustTorqueAllocator(AF)
    assert alloc.percent(0.0, 0.0, 0.0, 0.0) == [0.0] * 4
    assert alloc.percent(1000.0, 0.0, 0.0, 0.0) == [100.0] * 4
    assert alloc.percent(float("nan"), 0.0, 0.0, 0.0) == [0.0] * 4
    low = alloc.percent(AF.weight, 5.0, 0.0, 0.0)  # more roll torque than exists
    assert low[3] == 0.0 and low[1] > low[0]
