"""tools.loop_response: the closed loop's response to a position error in what the controllers see,
measured in one process on the stack's own plant, cascade and followers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tools.loop_response import LoopResponse, fit_sinusoid, format_table, parse_assignments


def test_the_fit_recovers_a_known_sinusoid_amid_a_constant():
    t = np.linspace(0.0, 30.0, 3001)
    y = 0.07 * np.sin(1.3 * t + 0.6) - 0.012
    amplitude, phase, mean = fit_sinusoid(t, y, 1.3)
    assert amplitude == pytest.approx(0.07, rel=1e-9)
    assert phase == pytest.approx(0.6, abs=1e-9)
    assert mean == pytest.approx(-0.012, abs=1e-12)
    # another frequency in the data is (nearly) orthogonal over many periods: it barely leaks in
    amplitude, _, _ = fit_sinusoid(t, y + 0.05 * np.sin(4.0 * t), 1.3)
    assert amplitude == pytest.approx(0.07, rel=0.03)


def test_slow_errors_are_flown_one_for_one():
    """Far below the loop's bandwidth the vehicle goes wherever its estimate says it is not: the truth
    moves by the error, against it (|T| → 1, phase → 180°)."""
    point = LoopResponse("nlgl", injection_settle_s=20.0).measure(0.3)
    assert point.gain == pytest.approx(1.0, abs=0.12)
    assert abs(abs(point.phase_deg) - 180.0) < 30.0
    assert abs(point.offset_m) < 0.03  # NLGL's own steady error on the helix: a centimetre or two


def test_the_pursuit_mode_amplifies_and_backstepping_does_not():
    """3D-NLGL steers only by yaw, through Table 3's yaw loop: a barely damped mode near 1.1 rad/s
    (README, The estimator).  Backstepping closes its own loop on position: nothing to ring."""
    nlgl = LoopResponse("nlgl", injection_settle_s=15.0, min_fit_s=23.0).measure(1.1)
    backstepping = LoopResponse("backstepping", injection_settle_s=15.0, min_fit_s=23.0).measure(1.1)
    assert nlgl.gain > 5.0  # measured 10.0 with this settling time (13.2 once fully rung up)
    assert backstepping.gain < 1.0
    assert "nlgl" in format_table({"nlgl": [nlgl], "backstepping": [backstepping]})


def test_the_autopilot_parameters_reach_the_loop():
    """A better damped yaw loop moves the mode: QP_YAW_KD 5 instead of Table 3's 3.5 at 1.1 rad/s."""
    damped = LoopResponse("nlgl", params={"QP_YAW_KD": 5.0}, injection_settle_s=15.0, min_fit_s=23.0).measure(1.1)
    assert damped.gain < 3.0


def test_bad_requests_are_refused_before_flying():
    with pytest.raises(ValueError):
        LoopResponse("no-such-follower")
    with pytest.raises(ValueError, match="open path"):
        LoopResponse("nlgl", path="line")
    with pytest.raises(ValueError, match="QP_NOPE"):
        LoopResponse("nlgl", params={"QP_NOPE": 1.0})
    assert parse_assignments(["QP_YAW_KD=5", " QP_VEL_KD = 0.2"]) == {"QP_YAW_KD": 5.0, "QP_VEL_KD": 0.2}
    with pytest.raises(ValueError, match="NAME=VALUE"):
        parse_assignments(["QP_YAW_KD"])
    assert math.isfinite(LoopResponse("nlgl").radius)
