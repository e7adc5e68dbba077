"""Feedback Linearisation follower (survey §4.3, Algorithm 2): the generated Lie derivatives against
finite differences of the vector fields of eq. (27) written out by hand here, the relative degree,
hand-derived β at hover, the refusals, the yaw-reference wrap, the f_z unwrapping, and closed loops
on the plant of sitl.dynamics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.followers import follower_params
from guidance.followers.base import FollowerError
from guidance.followers.feedback_linearisation import (
    FeedbackLinearisation,
    solve4,
    yaw_reference,
)
from guidance.followers.fl_lie import LIE
from guidance.paths import Helix, Polyline
from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.frames import unwrap_near
from quadpath_interfaces.records import VehicleState
from tests.closed_loop import fly_thrust_torque

AF = load_airframe()
M, G = AF.mass, AF.gravity
JXX, JYY, JZZ = AF.inertia
A, CLIMB, Z0 = 3.0, 1.0, 3.0
MODEL = (M, G, JXX, JYY, JZZ, A, CLIMB, Z0)
V_PATH = 0.5


# --- the extended system of eqs. (27) + (37), written out independently of fl_derive -------------
def drift(xe, variant):
    x, y, z, uw, vw, ww, p, q, r, phi, th, psi, z1, z2 = xe
    sf, cf, st, ct, ss, cs = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th), math.sin(psi), math.cos(psi)
    r4 = sf * q + cf * r
    theta_dot = q * cf - r * sf if variant == "consistent" else q * cf + r * sf
    return np.array([
        uw, vw, ww,
        (sf * ss + cf * st * cs) / M * z1, (-sf * cs + cf * st * ss) / M * z1, cf * ct / M * z1 - G,
        q * r * (JYY - JZZ) / JXX, p * r * (JZZ - JXX) / JYY, p * q * (JXX - JYY) / JZZ,
        p + st / ct * r4, theta_dot, r4 / ct,
        z2, 0.0,
    ])


def input_fields():
    cols = np.zeros((4, 14))
    cols[0, 13] = 1.0  # u1 -> ζ̇2
    cols[1, 6] = 1.0 / JXX
    cols[2, 7] = 1.0 / JYY
    cols[3, 8] = 1.0 / JZZ
    return cols


def generated(xe, variant, ang=None):
    """The generated function with ang = atan2(y, x) unless given."""
    if ang is None:
        ang = math.atan2(xe[1], xe[0])
    return LIE[variant](*xe, ang, *MODEL)


def chains(xe, variant):
    """[ξ1, ξ2, η1, η2] as lists, and α, β, from the generated code."""
    xi1, xi2, eta1, eta2, alpha, beta = generated(xe, variant)
    return [list(xi1), list(xi2), list(eta1), list(eta2)], np.array(alpha), np.array(beta)


def directional(xe, d, variant, eps):
    """Central differences of the linear states along d (ang kept continuous)."""
    ang0 = math.atan2(xe[1], xe[0])
    out = []
    for sgn in (1.0, -1.0):
        xp = xe + sgn * eps * d
        ang = ang0 + math.remainder(math.atan2(xp[1], xp[0]) - ang0, 2 * math.pi)
        xi1, xi2, eta1, eta2, _, _ = generated(xp, variant, ang)
        out.append([np.array(xi1), np.array(xi2), np.array(eta1), np.array(eta2)])
    return [(a - b) / (2.0 * eps) for a, b in zip(*out)]


def random_states(seed, n):
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(n):
        rho, ang = rng.uniform(1.0, 5.0), rng.uniform(-math.pi, math.pi)
        states.append(np.array([
            rho * math.cos(ang), rho * math.sin(ang), rng.uniform(0.0, 10.0),
            *rng.uniform(-1.0, 1.0, 3), *rng.uniform(-0.5, 0.5, 3),
            *rng.uniform(-0.3, 0.3, 2), rng.uniform(-math.pi, math.pi),
            rng.uniform(5.0, 15.0), rng.uniform(-2.0, 2.0),
        ]))
    return states


def _close(numeric, analytic, scale, rel=1e-6):
    assert abs(numeric - analytic) <= rel * max(abs(analytic), scale), (numeric, analytic, scale)


# --- the generated Lie derivatives ------------------------------------------------------------
@pytest.mark.parametrize("variant", ["consistent", "printed"])
def test_lie_derivatives_match_finite_differences_along_f_and_g(variant):
    degrees = (4, 4, 4, 2)
    cols = input_fields()
    for xe in random_states(1 if variant == "consistent" else 2, 12):
        states, alpha, beta = chains(xe, variant)
        f = drift(xe, variant)
        eps_f = 1e-6 / max(1.0, float(np.max(np.abs(f))))
        along_f = directional(xe, f, variant, eps_f)
        for i, rho in enumerate(degrees):
            scale = max(abs(v) for v in states[i][1:] + [alpha[i]]) + 1e-3
            for k in range(rho - 1):  # eq. (38): each linear state is L_f of the one below
                _close(along_f[i][k], states[i][k + 1], scale)
            _close(along_f[i][rho - 1], alpha[i], scale)  # eq. (40)
            row_scale = float(np.max(np.abs(beta[i])))
            for j in range(4):
                along_g = directional(xe, cols[j], variant, 1e-7)
                _close(along_g[i][rho - 1], beta[i, j], row_scale)  # eq. (41)
                for k in range(rho - 1):  # relative degree: L_g L_f^k h = 0 below ρ − 1
                    assert abs(along_g[i][k]) <= 1e-6 * row_scale, (i, j, k, along_g[i][k])


def test_relative_degree_is_4_4_4_2_with_a_full_rank_decoupling_matrix():
    for xe in random_states(3, 20):
        _, _, beta = chains(xe, "consistent")
        assert all(np.max(np.abs(beta[i])) > 0.0 for i in range(4))  # every output reaches an input
        assert np.linalg.matrix_rank(beta) == 4
        # consistent kinematics: the position outputs do not see τψ (structural zeros, exactly)
        assert beta[0, 3] == beta[1, 3] == beta[2, 3] == 0.0
        assert beta[3, 0] == beta[3, 1] == 0.0


def test_values_at_hover_on_the_helix_are_the_hand_derived_ones():
    # On the helix start (3, 0, 3), tangent yaw, level, ζ1 = m g, moving at V along the tangent.
    xe = np.array([3.0, 0.0, 3.0, 0.0, V_PATH, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2, M * G, 0.0])
    xi1, xi2, eta1, eta2, alpha, beta = generated(xe, "consistent")
    assert xi1[0] == pytest.approx(0.0, abs=1e-12)
    assert xi1[1] == pytest.approx(0.0, abs=1e-12)  # 2(x uʷ + y vʷ)
    assert xi1[2] == pytest.approx(2 * V_PATH**2, rel=1e-12)  # 2(uʷ² + vʷ²) + 2(x R1 + y R2) ζ1
    assert xi2[0] == pytest.approx(0.0, abs=1e-12)
    assert xi2[1] == pytest.approx(-CLIMB * V_PATH / A, rel=1e-12)  # wʷ − c (x vʷ − y uʷ)/ρ²
    assert eta1[1] == pytest.approx(V_PATH, rel=1e-12)  # A (x vʷ − y uʷ)/ρ²
    assert eta1[2] == pytest.approx(0.0, abs=1e-12)  # uniform circular motion: no along-arc acceleration
    assert eta2 == (math.pi / 2, 0.0)
    assert alpha[3] == 0.0
    expected = np.array([
        [0.0, 2 * A * G / JXX, 0.0, 0.0],  # h1: rolling tilts the thrust outwards (+x)
        [1.0 / M, 0.0, -G * CLIMB / (A * JYY), 0.0],  # h2: thrust lifts; pitching forward raises f_z
        [0.0, 0.0, G / JYY, 0.0],  # h3: pitching (nose down = θ > 0) pushes forward along the arc
        [0.0, 0.0, 0.0, 1.0 / JZZ],  # h4: ψ̈ = τψ / Jzz
    ])
    np.testing.assert_allclose(beta, expected, rtol=1e-12, atol=1e-12)


def test_decoupling_matrix_is_well_conditioned_along_the_helix():
    fl = FeedbackLinearisation(Helix(), {}, AF)
    for gamma in np.linspace(0.0, 4 * math.pi, 9):
        x, y = A * math.cos(gamma), A * math.sin(gamma)
        xe = np.array([x, y, CLIMB * gamma + Z0, -V_PATH * math.sin(gamma), V_PATH * math.cos(gamma),
                       CLIMB * V_PATH / A, 0.0, 0.0, 0.0, 0.0, 0.0, gamma + math.pi / 2, M * G, 0.0])
        _, _, beta = chains(xe, "consistent")
        scaled = beta * np.array(fl._col_scale)
        scaled /= np.max(np.abs(scaled), axis=1, keepdims=True)
        assert np.linalg.cond(scaled) < 20.0
        rhs = np.array([1.0, -2.0, 0.5, 3.0])
        np.testing.assert_allclose(solve4(beta, rhs, fl._col_scale), np.linalg.solve(beta, rhs), rtol=1e-10)


# --- refusals ---------------------------------------------------------------------------------
def _state(t=0.0, x=3.0, y=0.0, z=3.0, psi=math.pi / 2, **kw):
    base = dict(u=0.0, v=0.0, w=0.0, p=0.0, q=0.0, r=0.0, phi=0.0, theta=0.0)
    base.update(kw)
    return VehicleState(t, x, y, z, base["u"], base["v"], base["w"], base["p"], base["q"], base["r"],
                        base["phi"], base["theta"], psi)


@pytest.mark.parametrize("x, y", [(0.0, 0.0), (0.05, 0.0), (0.03, -0.04)])
def test_refuses_near_the_helix_axis_in_reset(x, y):
    fl = FeedbackLinearisation(Helix(), {}, AF)
    with pytest.raises(FollowerError, match="helix axis"):
        fl.reset(_state(x=x, y=y))


def test_refuses_near_the_helix_axis_in_update_without_nan():
    fl = FeedbackLinearisation(Helix(), {}, AF)
    fl.reset(_state(x=0.5, y=0.0))  # the survey's closest start: accepted
    out = fl.update(_state(t=0.004, x=0.5, y=0.0))
    assert all(math.isfinite(c) for c in out)
    for x in (0.09, 0.0):
        with pytest.raises(FollowerError, match="helix axis"):
            fl.update(_state(t=0.008, x=x, y=0.0))


def test_refuses_a_singular_decoupling_matrix():
    xe = np.array([3.0, 0.0, 3.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2, 0.0, 0.0])
    scale = (M, JXX / G, JYY / G, JZZ)
    assert solve4(generated(xe, "consistent")[5], (1.0, 1.0, 1.0, 1.0), scale) is None  # ζ1 = 0
    fl = FeedbackLinearisation(Helix(), {}, AF)
    fl.reset(_state())
    with pytest.raises(FollowerError, match="singular or ill-conditioned"):
        fl.update(_state(t=0.004, phi=math.pi / 2))  # cos φ = 0: no yaw authority, thrust horizontal
    fl.reset(_state())
    with pytest.raises(FollowerError, match="singularity"):
        fl.update(_state(t=0.004, theta=math.pi / 2))  # tan θ, sec θ of eq. (27)
    fl.reset(_state())
    fl._zeta1 = 0.0
    with pytest.raises(FollowerError, match="collapsed"):
        fl.update(_state(t=0.004))


def test_refuses_bad_input(monkeypatch):
    with pytest.raises(FollowerError, match="helix"):
        FeedbackLinearisation(Polyline([(0, 0, 1), (5, 0, 1), (5, 5, 1)]), {}, AF)
    with pytest.raises(FollowerError, match="theta_dot_row"):
        FeedbackLinearisation(Helix(), {"theta_dot_row": "sideways"}, AF)
    with pytest.raises(FollowerError, match="not a number"):
        FeedbackLinearisation(Helix(), {"k21": "lots"}, AF)
    import guidance.followers.feedback_linearisation as fl_module

    without_k21 = {k: v for k, v in follower_params("feedback-linearisation").items() if k != "k21"}
    monkeypatch.setattr(fl_module.FeedbackLinearisation, "defaults", classmethod(lambda cls: without_k21))
    with pytest.raises(FollowerError, match="k21"):
        FeedbackLinearisation(Helix(), {}, AF)
    monkeypatch.undo()
    fl = FeedbackLinearisation(Helix(), {}, AF)
    fl.reset(_state())
    with pytest.raises(FollowerError, match="non-finite"):
        fl.update(_state(t=0.004, q=float("nan")))
    with pytest.raises(FollowerError, match="backwards"):
        fl.update(_state(t=-1.0))


# --- references and unwrapping ------------------------------------------------------------------
def test_yaw_reference_is_the_tangent_within_pi_of_psi():
    # Algorithm 2 line 8: ϑ + π/2, moved by 2π to lie within π of ψ.
    assert yaw_reference(0.0, 0.0) == pytest.approx(math.pi / 2)
    ref = yaw_reference(math.pi - 0.1, -math.pi / 2 - 0.05)  # raw 3π/2 − 0.1; vehicle at −π/2 − 0.05
    assert ref == pytest.approx(-math.pi / 2 - 0.1, abs=1e-12)
    ref = yaw_reference(0.2, 4 * math.pi + 1.7)  # after two laps the vehicle's yaw is unwrapped
    assert ref == pytest.approx(4 * math.pi + math.pi / 2 + 0.2, abs=1e-12)
    for theta in np.linspace(-7.0, 7.0, 29):
        for psi in np.linspace(-10.0, 10.0, 41):
            ref = yaw_reference(float(theta), float(psi))
            assert abs(ref - psi) <= math.pi + 1e-12
            assert math.remainder(ref - theta - math.pi / 2, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_fz_is_unwrapped_across_laps():
    """errata 10: ϑ is tracked across laps, so h2 = z − (c ϑ + z0) stays ≈ 0 on the helix and h3 = A ϑ
    keeps growing; atan2 alone would make h2 jump by 2π c at the first half-lap (ϑ = π)."""
    assert unwrap_near(-math.pi + 0.01, math.pi - 0.01) == pytest.approx(math.pi + 0.01)
    fl = FeedbackLinearisation(Helix(), {}, AF)
    gammas = np.arange(0.0, 4 * math.pi + 0.5, 0.05)
    h2, h3, g_out = [], [], []
    for k, gamma in enumerate(gammas):
        s = _state(t=0.004 * k, x=A * math.cos(gamma), y=A * math.sin(gamma), z=CLIMB * gamma + Z0,
                   psi=gamma + math.pi / 2, u=V_PATH * math.hypot(A, CLIMB) / A)
        if k == 0:
            fl.reset(s)
        fl.update(s)
        st = fl.status()
        h2.append(st["h2"])
        h3.append(st["h3"])
        g_out.append(fl.gamma)
    np.testing.assert_allclose(h2, 0.0, atol=1e-9)
    np.testing.assert_allclose(g_out, gammas, atol=1e-9)
    np.testing.assert_allclose(h3, A * gammas, atol=1e-9)
    # reset on the second lap picks the lap of the closest point of the path
    fl2 = FeedbackLinearisation(Helix(), {}, AF)
    gamma = 2 * math.pi + 0.3
    fl2.reset(_state(x=A * math.cos(gamma), y=A * math.sin(gamma), z=CLIMB * gamma + Z0))
    assert fl2.gamma == pytest.approx(gamma, abs=1e-9)


def test_variants_are_reported_and_default_to_the_consistent_readings():
    assert FeedbackLinearisation(Helix(), {}, AF).variants() == {
        "theta_dot_row": "consistent", "yaw_rate_reference": "improved", "speed_reference": "printed"}
    printed = {"theta_dot_row": "printed", "yaw_rate_reference": "printed", "speed_reference": "along-helix"}
    assert FeedbackLinearisation(Helix(), printed, AF).variants() == printed


def test_update_is_plain_float_and_repeatable():
    """Plain floats (the cost per call is `quadpath bench`'s to measure), the same outputs for the same
    states, bit for bit."""
    s = _state(y=0.01, u=0.5, v=0.01, w=0.02, p=0.01, q=0.02, r=0.16, phi=0.05, theta=-0.02)
    runs = []
    for _ in range(2):
        fl = FeedbackLinearisation(Helix(), {}, AF)
        fl.reset(s)
        runs.append([fl.update(s._replace(t=0.004 * k)) for k in range(500)])
    assert runs[0] == runs[1]
    assert all(type(v) is float and math.isfinite(v) for out in runs[0] for v in out)


# --- closed loop on the plant (eqs. 1–7, 76 ms motor lag, gyroscopic torque) ---------------------
START = dict(x=3.0, y=0.0, z=3.0, psi=math.pi / 2)  # hover at the path start, tangent yaw, hover rpm


def _fly(params, duration_s):
    path = Helix()
    fl = FeedbackLinearisation(path, params, AF)
    run = fly_thrust_torque(fl, START, duration_s, rate_hz=fl.rate_hz, airframe=AF)
    crossings = [float(np.interp(2 * math.pi * k, run.gamma, run.t)) for k in (1, 2)]
    assert run.gamma[-1] > 4 * math.pi, "two laps not completed"
    sel = (run.t >= crossings[0]) & (run.t < crossings[1])
    dist, yaw_err = [], []
    for p, e in zip(run.position[sel], run.euler[sel]):
        c = path.closest(tuple(p))
        dist.append(c.distance)
        yaw_err.append(math.degrees(math.remainder(e[2] - path.heading(c.gamma), 2 * math.pi)))
    first = run.t < crossings[0]
    first_max = max(path.closest(tuple(p)).distance for p in run.position[first][::10])
    return {"lap_time_s": crossings[1] - crossings[0], "mean_distance_m": float(np.mean(dist)),
            "max_distance_m": float(np.max(dist)), "mean_yaw_error_deg": float(np.mean(yaw_err)),
            "mean_abs_yaw_error_deg": float(np.mean(np.abs(yaw_err))), "first_lap_max_distance_m": first_max,
            "motor_percent_max": float(np.max(run.motor_percent))}


def test_closed_loop_two_laps_from_hover_at_the_path_start():
    m = _fly({}, 80.0)
    # Drag-free plant, model = plant: once converged the law is exact (the motor lag only acts in
    # transients: ~2.6 mm worst in the first lap, ~0.06 mm with the lag removed).
    assert m["mean_distance_m"] < 1e-5  # acceptance: < 0.005 m
    assert m["max_distance_m"] < 1e-4
    assert 1e-4 < m["first_lap_max_distance_m"] < 0.01
    # Algorithm 2 line 7: ḣ3 = A ϑ̇ = V_path, so one lap takes 2πA / V_path.
    assert m["lap_time_s"] == pytest.approx(2 * math.pi * A / V_PATH, abs=0.02)  # 37.70 s
    assert m["mean_abs_yaw_error_deg"] < 0.01  # the improved yaw-rate reference has no bias
    assert m["motor_percent_max"] < 60.0


def test_closed_loop_printed_yaw_rate_reference_leaves_the_built_in_yaw_bias():
    m = _fly({"yaw_rate_reference": "printed"}, 80.0)
    bias = -math.degrees(-10.0 * (V_PATH / A) / -29.0)  # −K42 ϑ̇ / K41 (errata 11)
    assert bias == pytest.approx(-3.293, abs=1e-3)
    assert m["mean_yaw_error_deg"] == pytest.approx(bias, abs=0.02)
    assert m["mean_distance_m"] < 1e-5  # the yaw does not disturb the position outputs


def test_closed_loop_speed_along_the_helix():
    m = _fly({"speed_reference": "along-helix"}, 84.0)
    assert m["lap_time_s"] == pytest.approx(2 * math.pi * math.hypot(A, CLIMB) / V_PATH, abs=0.02)  # 39.74 s
    assert m["mean_distance_m"] < 1e-5
