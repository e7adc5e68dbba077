"""Backstepping follower (survey §4.2, Algorithm 1): its pieces against hand-derived values and
invariants, the misprint variants (paper-errata.md items 1–5), and one closed loop on the plant.

Frames: the follower works in the frame of the survey's reference [15] (y and z negated).  Where a
test builds vectors for the module's pure functions it builds them in that frame."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest

from guidance.followers import follower_params, make_follower
from guidance.followers.backstepping import (
    CONSISTENT,
    PRINTED,
    VARIANTS,
    Backstepping,
    DerivativeFilter,
    desired_axes,
    desired_axes_rate,
    sigmoid,
    sigmoid_rate,
    timing_law,
    vee_of_rd_rate,
)
from guidance.followers.base import FollowerError
from guidance.paths import Helix, Polyline
from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.frames import rotation_matrix, world_to_body, wrap_pi
from quadpath_interfaces.records import VehicleState
from tests.closed_loop import fly_thrust_torque

AIRFRAME = load_airframe()
GAMMA_DOT_D = 0.5 / 3.0  # eq. (45): V_path / A
LAP_S = 2.0 * math.pi * 3.0 / 0.5  # 37.699 s (paper-errata item 7)


def _unit(v):
    n = math.sqrt(sum(c * c for c in v))
    return tuple(c / n for c in v)


def _close(a, b, tol):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _det(c1, c2, c3):
    return sum(x * y for x, y in zip(c1, _cross(c2, c3)))


def on_path_state(path, gamma, gamma_dot, t=0.0, phi=0.0, theta=0.0, psi=None, offset=(0.0, 0.0, 0.0)):
    """A vehicle at p_d(γ) + offset moving with ṗ_d = p′_d γ̇ (survey frames), attitude as given."""
    p = path.point(gamma)
    tangent = path.tangent(gamma)
    psi = path.heading(gamma) if psi is None else psi
    u, v, w = world_to_body(rotation_matrix(phi, theta, psi), tuple(c * gamma_dot for c in tangent))
    return VehicleState(t, p[0] + offset[0], p[1] + offset[1], p[2] + offset[2], u, v, w,
                        0.0, 0.0, 0.0, phi, theta, psi)


def first_output(params=None, **state_kw):
    follower = Backstepping(Helix(), params or {}, AIRFRAME)
    state = on_path_state(follower.path, 0.0, GAMMA_DOT_D, **state_kw)
    follower.reset(state)
    return follower, follower.update(state)


# --- parameters and variants ----------------------------------------------------------------------
def test_table4_section_carries_the_paper_gains():
    p = follower_params("backstepping")
    assert (p["k1"], p["k2"], p["k3"], p["k4"], p["k_gamma"]) == (2.0, 1.0, 50.0, 2.0, 50.0)
    assert (p["l1"], p["l2"], p["p_max"], p["k_f"]) == (10.0, 2.0, 1.0, 10.0)
    assert (p["rate_hz"], p["v_path_mps"]) == (250.0, 0.5)
    assert all(p[name] == CONSISTENT for name in VARIANTS)


def test_variants_are_reported_and_checked():
    follower = Backstepping(Helix(), {}, AIRFRAME)
    assert follower.variants() == {name: CONSISTENT for name in VARIANTS}
    assert set(VARIANTS) == {"path_frame", "r1d_sign", "omega_vee", "timing_law", "yaw_feedforward"}
    chosen = Backstepping(Helix(), {"omega_vee": "printed", "timing_law": "PRINTED"}, AIRFRAME).variants()
    assert chosen["omega_vee"] == PRINTED and chosen["timing_law"] == PRINTED and chosen["r1d_sign"] == CONSISTENT
    with pytest.raises(FollowerError, match="omega_vee"):
        Backstepping(Helix(), {"omega_vee": "transposed"}, AIRFRAME)


def test_refuses_paths_with_corners_and_bad_use():
    with pytest.raises(FollowerError, match="corners"):
        Backstepping(Polyline([(0, 0, 3), (5, 0, 3), (5, 5, 3)]), {}, AIRFRAME)
    with pytest.raises(FollowerError, match="airframe"):
        Backstepping(Helix(), {}, None)
    follower = make_follower("backstepping", Helix(), follower_params("backstepping"), AIRFRAME)
    assert isinstance(follower, Backstepping) and follower.variants()["omega_vee"] == CONSISTENT
    state = on_path_state(follower.path, 0.0, 0.0)
    with pytest.raises(FollowerError, match="reset"):
        follower.update(state)
    follower.reset(state)
    follower.update(state._replace(t=1.0))
    with pytest.raises(FollowerError, match="backwards"):
        follower.update(state._replace(t=0.5))
    with pytest.raises(FollowerError, match="non-finite"):
        follower.update(state._replace(t=2.0, z=math.nan))


# --- eq. (10) and line 5 --------------------------------------------------------------------------
def test_sigmoid_hand_values_and_bound():
    assert _close(sigmoid((3.0, 4.0, 0.0), 1.0), (0.5, 4.0 / 6.0, 0.0), 1e-15)  # ‖x‖ = 5
    assert _close(sigmoid((0.0, 0.0, -1.0), 2.0), (0.0, 0.0, -1.0), 1e-15)
    big = sigmoid((1e6, -2e6, 3e6), 1.5)
    assert 1.49 < math.sqrt(sum(c * c for c in big)) < 1.5  # bounded by p_max
    # at e₁ = 0 the Jacobian is p_max I
    assert _close(sigmoid_rate((0.0, 0.0, 0.0), (0.3, -0.2, 0.1), 2.0), (0.6, -0.4, 0.2), 1e-15)


@pytest.mark.parametrize("seed", range(5))
def test_sigmoid_rate_matches_finite_differences(seed):
    rng = random.Random(seed)
    x = tuple(rng.uniform(-2, 2) * 10 ** rng.uniform(-3, 0) for _ in range(3))
    x_dot = tuple(rng.uniform(-1, 1) for _ in range(3))
    p_max, h = rng.uniform(0.5, 2.0), 1e-6
    plus = sigmoid(tuple(a + h * b for a, b in zip(x, x_dot)), p_max)
    minus = sigmoid(tuple(a - h * b for a, b in zip(x, x_dot)), p_max)
    numeric = tuple((a - b) / (2 * h) for a, b in zip(plus, minus))
    assert _close(sigmoid_rate(x, x_dot, p_max), numeric, 1e-8)


# --- eqs. (18), (23), (24) ------------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(6))
def test_desired_attitude_is_a_rotation_only_with_the_minus_sign(seed):
    rng = random.Random(seed)
    r3d = _unit((rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4), 1.0))
    tangent = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-1, 1))
    r1d, r2d, _, _ = desired_axes(r3d, tangent, CONSISTENT)
    for a, b, expected in ((r1d, r1d, 1), (r2d, r2d, 1), (r1d, r2d, 0), (r1d, r3d, 0), (r2d, r3d, 0)):
        assert abs(sum(x * y for x, y in zip(a, b)) - expected) < 1e-12
    assert _close(_cross(r1d, r2d), r3d, 1e-12)
    assert abs(_det(r1d, r2d, r3d) - 1.0) < 1e-12
    assert sum(x * y for x, y in zip(r1d, tangent)) > 0.0  # forward along the path
    p1d, p2d, _, _ = desired_axes(r3d, tangent, PRINTED)  # line 15 (errata 2)
    assert _close(p1d, tuple(-c for c in r1d), 1e-15) and p2d == r2d
    assert abs(_det(p1d, p2d, r3d) + 1.0) < 1e-12
    assert _close(_cross(p1d, p2d), tuple(-c for c in r3d), 1e-12)


def test_desired_attitude_hand_value_at_the_helix_start():
    # Hover at (3, 0, 3) in [15]'s frame: r₃d = u₃ (down), p′_d = flip(0, 3, 1) = (0, −3, −1).
    r1d, r2d, na, nb = desired_axes((0.0, 0.0, 1.0), (0.0, -3.0, -1.0))
    assert _close(r1d, (0.0, -1.0, 0.0), 1e-15) and _close(r2d, (1.0, 0.0, 0.0), 1e-15)
    assert na == pytest.approx(3.0) and nb == pytest.approx(3.0)


@pytest.mark.parametrize("sign", [CONSISTENT, PRINTED])
def test_desired_attitude_rate_matches_finite_differences(sign):
    helix = Helix()
    w = (0.3, -0.2, 0.05)
    gamma0, gamma_dot = 0.7, 0.4

    def axes(t):
        r3d = _unit((0.1 + w[0] * t, -0.05 + w[1] * t, 1.0 + w[2] * t))
        tangent = helix.tangent(gamma0 + gamma_dot * t)
        return r3d, tangent, desired_axes(r3d, tangent, sign)

    h = 1e-6
    r3d, tangent, (r1d, r2d, na, nb) = axes(0.0)
    r3p, _, (r1p, r2p, _, _) = axes(h)
    r3m, _, (r1m, r2m, _, _) = axes(-h)
    r3d_dot = tuple((a - b) / (2 * h) for a, b in zip(r3p, r3m))
    tangent_dot = tuple(c * gamma_dot for c in helix.curvature(gamma0))
    r1d_dot, r2d_dot = desired_axes_rate(r3d, r3d_dot, tangent, tangent_dot, r1d, r2d, na, nb, sign)
    assert _close(r1d_dot, tuple((a - b) / (2 * h) for a, b in zip(r1p, r1m)), 1e-7)
    assert _close(r2d_dot, tuple((a - b) / (2 * h) for a, b in zip(r2p, r2m)), 1e-7)


@pytest.mark.parametrize("seed", range(4))
def test_vee_of_rd_transpose_rd_rate(seed):
    rng = random.Random(seed)
    rows = rotation_matrix(rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
    cols = [tuple(rows[i][j] for i in range(3)) for j in range(3)]
    omega = tuple(rng.uniform(-2, 2) for _ in range(3))
    # Ṙ_d = R_d S(ω): column j moves as R_d (ω × e_j)
    basis = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    dots = [tuple(sum(rows[i][k] * _cross(omega, e)[k] for k in range(3)) for i in range(3)) for e in basis]
    got = vee_of_rd_rate(*cols, *dots, CONSISTENT)
    assert _close(got, omega, 1e-12)
    y = tuple(rng.uniform(-1, 1) for _ in range(3))  # S(ω_d) y = ω_d × y, with S = R_dᵀ Ṙ_d
    s_y = tuple(sum(sum(cols[i][k] * dots[j][k] for k in range(3)) * y[j] for j in range(3)) for i in range(3))
    assert _close(s_y, _cross(got, y), 1e-12)
    assert _close(vee_of_rd_rate(*cols, *dots, PRINTED), tuple(-c for c in omega), 1e-12)  # errata 3


# --- eq. (20) and its integration ------------------------------------------------------------------
def test_timing_law_hand_values():
    helix = Helix()
    tangent, curvature = helix.tangent(0.0), helix.curvature(0.0)
    zero = (0.0, 0.0, 0.0)

    def law(gamma, gamma_dot, acc=zero, kind=CONSISTENT):
        return timing_law(gamma, gamma_dot, GAMMA_DOT_D, tangent, curvature, acc, 50.0, 1.0, kind)

    assert law(0.0, GAMMA_DOT_D) == pytest.approx(0.0, abs=1e-15)  # locked: p″_d ⊥ p′_d on a helix
    assert law(0.0, GAMMA_DOT_D + 0.1) == pytest.approx(-50.0 * 0.1 / 1.1, rel=1e-12)
    lag = tuple(-0.4 * c for c in tangent)  # k₁²k₂e₂ + k₁σ̇ when the vehicle lags by 0.1 γ̇ (k₁ = 2)
    assert law(0.0, GAMMA_DOT_D, lag) == pytest.approx(-0.4 * math.sqrt(10.0), rel=1e-12)
    # printed line 8 regulates γ, not γ̇: at γ = 0 it pushes by k_γ σ(γ̇_d) = 50/7 although γ̇ = γ̇_d
    assert law(0.0, GAMMA_DOT_D, kind=PRINTED) == pytest.approx(50.0 / 7.0, rel=1e-12)
    assert law(GAMMA_DOT_D, 0.3, kind=PRINTED) == pytest.approx(0.0, abs=1e-15)


def _kinematic_run(params, seconds):
    """A vehicle that is always exactly at the virtual point (e₁ = ė₁ = 0), at irregular call times,
    so only the timing law moves γ: the follower's own double integration of γ̈ is what is tested."""
    follower = Backstepping(Helix(), params, AIRFRAME)
    follower.reset(on_path_state(follower.path, 0.0, 0.0))
    t, gamma, gamma_dot, gamma_ddot = 0.0, follower.gamma, follower.status().extra["gamma_dot"], 0.0
    log = []
    k = 0
    while t < seconds:
        dt = 0.0 if k == 0 else (0.003 if k % 2 else 0.005)
        t += dt
        gamma, gamma_dot = gamma + gamma_dot * dt + 0.5 * gamma_ddot * dt * dt, gamma_dot + gamma_ddot * dt
        follower.update(on_path_state(follower.path, gamma, gamma_dot, t=t))
        st = follower.status()
        assert st["gamma"] == pytest.approx(gamma, abs=1e-12) and st["distance_m"] < 1e-9
        gamma_ddot = st["gamma_ddot"]
        log.append((t, gamma, gamma_dot, gamma_ddot))
        k += 1
    return np.array(log)


def test_timing_law_locks_gamma_dot_to_its_desired_value():
    run = _kinematic_run({"initial_gamma_dot": 0.0}, 10.0)
    assert run[0, 3] == pytest.approx(50.0 / 7.0, rel=1e-9)  # −k_γ σ(0 − γ̇_d), hand value
    after = run[run[:, 0] >= 0.5]
    assert np.abs(after[:, 2] - GAMMA_DOT_D).max() < 1e-6
    assert run[-1, 1] == pytest.approx(GAMMA_DOT_D * run[-1, 0], abs=0.01)  # γ ≈ γ̇_d t after 10 s
    printed = _kinematic_run({"initial_gamma_dot": 0.0, "timing_law": "printed"}, 10.0)
    # σ(γ − γ̇_d) holds γ near the number γ̇_d (an undamped swing about it): the virtual point never
    # leaves the start, where the consistent law is past γ = 1.6
    assert printed[:, 1].max() < 0.5 and printed[:, 1].min() > -0.2 and abs(printed[:, 2]).max() > 0.5


def test_derivative_filter_follows_the_continuous_filter_on_a_ramp():
    filt = DerivativeFilter(10.0)
    slope, t, x = 2.5, 0.0, (1.0, -4.0)
    assert filt.rate(x, 0.0) == (0.0, 0.0)  # x̂(0) = x(0)
    for k in range(500):
        dt = 0.003 if k % 3 else 0.007
        t += dt
        x = (x[0] + slope * dt, x[1] - 2 * slope * dt)
        rate = filt.rate(x, dt)
        expected = slope * (1.0 - math.exp(-10.0 * t))
        assert rate[0] == pytest.approx(expected, rel=1e-9) and rate[1] == pytest.approx(-2 * expected, rel=1e-9)
    assert rate[0] == pytest.approx(slope, rel=1e-6)


# --- frames: line 1 (with errata 1) and line 22 ---------------------------------------------------
def test_tracks_the_true_helix_not_its_mirror():
    follower, out = first_output()
    m, g = AIRFRAME.mass, AIRFRAME.gravity
    st = follower.status()
    assert st["distance_m"] < 1e-12 and st["gamma_ddot"] == pytest.approx(0.0, abs=1e-12)
    assert out.thrust == pytest.approx(m * g, rel=1e-12)  # T = r₃dᵀ r₃ T_d = the vertical part of T_d
    # T_d = m ‖g u₃ − p″_d γ̇²‖: gravity and the centripetal A γ̇² (eq. 11)
    assert st["thrust_d_n"] == pytest.approx(m * math.hypot(g, 3.0 * GAMMA_DOT_D ** 2), rel=1e-12)
    mirror, _ = first_output({"path_frame": "printed"})
    assert mirror.status().distance_m == pytest.approx(6.0, rel=1e-12)  # (3, 0, 3) vs (3, 0, −3)


def test_torques_come_back_in_the_survey_body_frame():
    """Restoring torques for attitude errors, in the survey's body frame (line 22).

    With ω = 0 and the vehicle on the path: roll/pitch follow ω̇ = (k₃k₄ + 1 + g²/k₁²) b_xy (eq. 16,
    the g²/k₁² from T_d Rᵀė₂ once the tilted thrust accelerates the vehicle), yaw follows the PD of
    eq. (19), −l₁ l₂ sin δ.  On the path the yaw torque turns left with the helix:
    ω̇₃ = (l₁ + l₂) γ̇_d, from the desired frame turning at γ̇_d."""
    jx, jy, jz = AIRFRAME.inertia
    g, k1, k3, k4, l1, l2 = AIRFRAME.gravity, 2.0, 50.0, 2.0, 10.0, 2.0
    gain = k3 * k4 + 1.0 + g * g / (k1 * k1)
    _, base = first_output()
    assert base.tau_psi == pytest.approx(jz * (l1 + l2) * GAMMA_DOT_D, rel=0.05)
    assert abs(base.tau_theta) < 1e-4
    _, nose_down = first_output(theta=0.05)  # θ > 0 tilts thrust forward: pitch back
    assert nose_down.tau_theta - base.tau_theta == pytest.approx(-jy * gain * math.sin(0.05), rel=0.02)
    _, rolled = first_output(phi=0.05)
    assert rolled.tau_phi - base.tau_phi == pytest.approx(-jx * gain * math.sin(0.05), rel=0.02)
    _, yawed = first_output(psi=math.pi / 2 + 0.1)  # yawed left of the tangent: turn right
    assert yawed.tau_psi - base.tau_psi == pytest.approx(-jz * l1 * l2 * math.sin(0.1), rel=0.02)
    # 0.1 m outside the helix (ψ = 90°, so to the right): σ = 0.1/1.1, k₁²k₂σ in r₃d's tilt (b)
    # and the k₄ T_d/(m k₁) σ of e₄ (eq. 15) both roll left, towards the centre
    sigma = 0.1 / 1.1
    _, outside = first_output(offset=(0.1, 0.0, 0.0))
    roll_acc = (k3 * k4 + 1.0) * k1 * k1 * sigma / g + k4 * g / k1 * sigma
    assert outside.tau_phi - base.tau_phi == pytest.approx(-jx * roll_acc, rel=0.02)
    _, low = first_output(offset=(0.0, 0.0, -0.1))  # below the path: more thrust
    assert low.thrust > base.thrust + 0.2


def test_printed_vee_and_r1d_reverse_the_yaw_feed_forward():
    """Both misprints turn ω_d₃ into −ω_d₃: the ±l₂ ω₃d term of eq. (19) flips, (l₁ + l₂) → (l₁ − l₂)."""
    jz, l2 = AIRFRAME.inertia[2], 2.0
    _, base = first_output()
    for name in ("omega_vee", "r1d_sign"):
        _, out = first_output({name: "printed"})
        assert out.tau_psi - base.tau_psi == pytest.approx(-2.0 * jz * l2 * GAMMA_DOT_D, rel=0.02)


def test_printed_yaw_feedforward_adds_the_yaw_part_of_eq16_again():
    """Errata 5: the printed eq. (16) adds (d/dt(Rᵀ R_d ω_d))₃ on top of ω̇₃c.  At the first call
    (ω̇_d = 0 from its filter) that is ((Rᵀ R_d ω_d) × ω)₃ in [15]'s frame.  R_d turns with the
    helix, R_d ω_d ≈ −γ̇_d u₃ (z down), so rolled by φ and rolling at p it is γ̇_d sin φ p:
    in the survey's body frame Δτ_ψ = −J_z γ̇_d sin φ p."""
    jz, phi, p = AIRFRAME.inertia[2], 0.3, 2.0
    outputs = {}
    for kind in (CONSISTENT, PRINTED):
        follower = Backstepping(Helix(), {"yaw_feedforward": kind}, AIRFRAME)
        state = on_path_state(follower.path, 0.0, GAMMA_DOT_D, phi=phi)._replace(p=p)
        follower.reset(state)
        outputs[kind] = follower.update(state)
    delta = outputs[PRINTED].tau_psi - outputs[CONSISTENT].tau_psi
    assert delta == pytest.approx(-jz * GAMMA_DOT_D * math.sin(phi) * p, rel=0.03)
    assert outputs[PRINTED][:3] == outputs[CONSISTENT][:3]  # thrust, roll and pitch untouched


def test_update_is_plain_float_and_repeatable():
    """The law runs in plain floats (its cost per call is measured by `quadpath bench`, not here) and
    two followers fed the same states give the same outputs, bit for bit."""
    runs = []
    for _ in range(2):
        follower = Backstepping(Helix(), {}, AIRFRAME)
        state = on_path_state(follower.path, 0.0, GAMMA_DOT_D, offset=(0.01, -0.02, 0.01))
        state = state._replace(p=0.01, q=-0.02, r=0.1)
        follower.reset(state)
        runs.append([follower.update(state._replace(t=k * 0.004)) for k in range(500)])
    assert runs[0] == runs[1]
    assert all(type(v) is float and math.isfinite(v) for out in runs[0] for v in out)


# --- closed loop on the plant (sitl.dynamics + inverse eq. 7), 2 laps from hover at the start -----
def _fly(params):
    path = Helix()
    follower = Backstepping(path, params, AIRFRAME)
    run = fly_thrust_torque(follower, {"x": 3.0, "y": 0.0, "z": 3.0, "psi": math.pi / 2}, 80.0, rate_hz=250.0)
    gammas, dists, yaw_err = [], [], []
    previous = 0.0
    for p, euler in zip(run.position, run.euler):
        c = path.closest(tuple(p), previous - 0.5, previous + 0.5)
        previous = c.gamma
        gammas.append(c.gamma)
        dists.append(c.distance)
        yaw_err.append(wrap_pi(euler[2] - path.heading(c.gamma)))
    gammas = np.array(gammas)
    assert gammas[-1] > 4.0 * math.pi, "two laps not completed"
    i0, i1 = int(np.argmax(gammas >= 2.0 * math.pi)), int(np.argmax(gammas >= 4.0 * math.pi))
    lap = slice(i0, i1)
    slope = np.polyfit(run.t[lap], run.gamma[lap], 1)[0]
    return {
        "lap_time_s": run.t[i1] - run.t[i0],
        "mean_distance_m": float(np.mean(dists[lap])),
        "max_distance_m": float(np.max(dists[lap])),
        "mean_abs_yaw_error_deg": float(np.degrees(np.mean(np.abs(yaw_err[lap])))),
        "gamma_dot": slope,
        "max_motor_percent": float(run.motor_percent[lap].max()),
    }


@pytest.fixture(scope="module")
def consistent_flight():
    return _fly({})


def test_closed_loop_follows_the_helix(consistent_flight):
    m = consistent_flight
    assert m["mean_distance_m"] < 0.005  # the acceptance target of the full stack
    assert m["mean_distance_m"] < 2e-4 and m["max_distance_m"] < 5e-4  # offline, drag-free: ~0.03 mm
    # eq. (18) puts r₁d along p′_d projected ⟂ the tilted thrust, 0.16° off the horizontal tangent
    assert m["mean_abs_yaw_error_deg"] < 0.3
    assert m["lap_time_s"] == pytest.approx(LAP_S, abs=0.05)  # γ̇ locked to V_path / A
    assert m["gamma_dot"] == pytest.approx(GAMMA_DOT_D, rel=1e-4)
    assert m["max_motor_percent"] < 60.0  # steady: no saturation


def test_closed_loop_printed_vee_leaves_a_yaw_offset(consistent_flight):
    printed = _fly({"omega_vee": "printed"})
    assert 1.5 < printed["mean_abs_yaw_error_deg"] < 3.0  # errata 3: about 2°
    assert printed["mean_abs_yaw_error_deg"] > 5 * consistent_flight["mean_abs_yaw_error_deg"]
    assert printed["mean_distance_m"] < 5e-4 and printed["lap_time_s"] == pytest.approx(LAP_S, abs=0.05)
