"""The linear MPC follower (guidance.followers.mpc): its prediction against a simulated double
integrator, its unconstrained optimum against numpy's least squares, its bounds, its horizon, its
output, its parameter checks, and one helix lap over the real processes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from guidance.api import ParameterError, VehicleState
from guidance.followers.mpc import Mpc
from guidance.paths import Circle, Helix, Line

PARAMS = {"v_path_mps": 0.5, "horizon_s": 1.5, "step_s": 0.1, "weight_position": 1.0, "weight_velocity": 0.3,
          "weight_acceleration": 0.05, "speed_max_mps": 1.5, "accel_max_mps2": 1.5, "velocity_lead_s": 0.32}


def state(x, y, z, psi=0.0, u=0.0, v=0.0) -> VehicleState:
    return VehicleState(0.0, x, y, z, u, v, 0, 0, 0, 0, 0, 0, psi)


def mpc(path, **overrides) -> Mpc:
    f = Mpc(path, {**PARAMS, **overrides})
    f.reset(state(*path.point(path.gamma_start)))
    return f


def rollout(p0, v0, accels, dt):
    """Positions and velocities after each step of a double integrator, integrated here step by step."""
    p, v = np.array(p0, dtype=float), np.array(v0, dtype=float)
    ps, vs = [], []
    for a in accels:
        p = p + v * dt + 0.5 * np.asarray(a) * dt * dt
        v = v + np.asarray(a) * dt
        ps.append(p.copy())
        vs.append(v.copy())
    return np.array(ps), np.array(vs)


def least_squares_by_hand(f: Mpc, p0, v0, r, w) -> np.ndarray:
    """The unconstrained optimum, built independently: the cost's columns from unit-input rollouts."""
    n, dt = f.n, f.dt
    qp, qv, ra = (math.sqrt(PARAMS[k]) for k in ("weight_position", "weight_velocity", "weight_acceleration"))
    free_p, free_v = rollout(p0, v0, np.zeros((n, 2)), dt)
    cols = []
    for j in range(2 * n):
        e = np.zeros(2 * n)
        e[j] = 1.0
        pj, vj = rollout((0, 0), (0, 0), e.reshape(n, 2), dt)
        cols.append(np.concatenate((qp * pj.ravel(), qv * vj.ravel(), ra * e)))
    a = np.array(cols).T
    b = np.concatenate((qp * (r - free_p).ravel(), qv * (w - free_v).ravel(), np.zeros(2 * n)))
    return np.linalg.lstsq(a, b, rcond=None)[0]


def test_prediction_matrices_match_a_simulated_double_integrator():
    f = mpc(Circle())
    rng = np.random.default_rng(1)
    accels = rng.normal(0, 1, (f.n, 2))
    p0, v0 = np.array([0.3, -1.0]), np.array([0.2, 0.4])
    ps, vs = rollout(p0, v0, accels, f.dt)
    u = accels.ravel()
    assert (np.tile(p0, f.n) + f.k_dt * np.tile(v0, f.n) + f.s_p @ u) == pytest.approx(ps.ravel(), abs=1e-12)
    assert (np.tile(v0, f.n) + f.s_v @ u) == pytest.approx(vs.ravel(), abs=1e-12)


def test_unconstrained_solution_matches_numpy_least_squares():
    f = mpc(Circle())
    g = 1.0
    p0 = np.array(f.path.point(g)[:2]) * 1.02  # 6 cm outside the circle
    v0 = np.array([-0.45, 0.25])
    r, w = f.reference(g)
    u, info = f.solve(p0, v0, r, w)
    assert info["solver"] == "lstsq" and info["active"] is False
    assert u == pytest.approx(least_squares_by_hand(f, p0, v0, r, w), abs=1e-9)


def test_the_reference_moves_along_the_path_at_v_path():
    f = mpc(Line(start=(0.0, 0.0, 3.0), direction=(3.0, 4.0, 0.0), length_m=20.0))
    r, w = f.reference(2.0)
    steps = np.arange(1, f.n + 1) * 0.5 * f.dt
    assert r == pytest.approx(np.outer(2.0 + steps, [0.6, 0.8]), abs=1e-9)
    assert w == pytest.approx(np.tile([0.3, 0.4], (f.n, 1)), abs=1e-9)


def test_on_a_line_at_v_path_with_no_error_it_holds_v_path_along_the_tangent():
    f = mpc(Line(start=(0.0, 0.0, 3.0), direction=(1.0, 1.0, 0.0), length_m=20.0))
    p = f.path.point(3.0)
    sp = f.update(state(*p, psi=math.pi / 4, u=0.5))
    assert np.abs(f.plan).max() == pytest.approx(0.0, abs=1e-9)
    assert (sp.u, sp.v) == pytest.approx((0.5, 0.0), abs=1e-9)
    assert sp.yaw == pytest.approx(math.pi / 4)
    assert sp.z == pytest.approx(3.0)


def test_the_output_is_the_velocity_after_the_lead_in_the_body_axes():
    f = mpc(Circle())
    g = 1.0
    x, y, z = f.path.point(g)
    st = state(x * 1.02, y * 1.02, z, psi=f.path.heading(g) + 0.1, u=0.4, v=0.05)
    sp = f.update(st)
    vx, vy, _ = st.world_velocity()
    cx, cy = vx + f.plan[0, 0] * 0.32, vy + f.plan[0, 1] * 0.32
    c, s = math.cos(st.psi), math.sin(st.psi)
    assert sp.u == pytest.approx(c * cx + s * cy, abs=1e-12)
    assert sp.v == pytest.approx(-s * cx + c * cy, abs=1e-12)
    assert sp.yaw == pytest.approx(f.path.heading(f.gamma))
    extra = f.status().extra
    assert extra["solve_us"] > 0 and extra["iterations"] == 0 and extra["solver_status"] == 0


def test_far_from_the_path_the_bounds_hold_and_the_solver_says_so():
    f = mpc(Circle())
    st = state(8.0, 5.0, 3.0, psi=0.3, u=0.8, v=-0.4)
    f.update(st)
    extra = f.status().extra
    assert extra["solver"] == "nnls-ldp" and extra["active"] is True
    assert extra["solver_status"] == 0 and extra["iterations"] >= 1
    a = f.plan
    vel = np.array(st.world_velocity()[:2]) + np.cumsum(a, axis=0) * f.dt
    assert np.hypot(a[:, 0], a[:, 1]).max() <= PARAMS["accel_max_mps2"] + 1e-6
    assert np.hypot(vel[:, 0], vel[:, 1]).max() <= PARAMS["speed_max_mps"] + 1e-6
    # a bound is really active: the unconstrained optimum breaks one
    r, w = f.reference(f.gamma)
    free = least_squares_by_hand(f, (8.0, 5.0), st.world_velocity()[:2], r, w).reshape(-1, 2)
    assert np.hypot(free[:, 0], free[:, 1]).max() > PARAMS["accel_max_mps2"]
    # and the constrained optimum is no worse than the unconstrained one scaled into the bounds
    cost = lambda u: float(np.sum((f.a_matrix @ u - f.rhs(np.array([8.0, 5.0]), np.array(st.world_velocity()[:2]),
                                                           r, w)) ** 2))
    scale = min(1.0, 0.9 * PARAMS["accel_max_mps2"] / np.hypot(free[:, 0], free[:, 1]).max())
    scaled = free.ravel() * scale
    assert np.max(f.g_u @ scaled - f.bounds_rhs(np.array(st.world_velocity()[:2]))) <= 0  # a feasible rival
    assert cost(f.plan.ravel()) <= cost(scaled) + 1e-9
    assert cost(f.plan.ravel()) >= cost(free.ravel()) - 1e-9


def test_the_bounded_solution_is_the_qp_optimum():
    """Against scipy's SLSQP on the same QP (cost ‖A U − b‖², rows G U ≤ h), solved to a tight tolerance."""
    from scipy.optimize import minimize

    f = mpc(Circle())
    st = state(8.0, 5.0, 3.0, psi=-2.5, u=1.0, v=-0.3)
    f.update(st)
    p0, v0 = np.array([8.0, 5.0]), np.array(st.world_velocity()[:2])
    r, w = f.reference(f.gamma)
    b, h = f.rhs(p0, v0, r, w), f.bounds_rhs(v0)
    a = f.a_matrix
    res = minimize(lambda x: (0.5 * float((a @ x - b) @ (a @ x - b)), a.T @ (a @ x - b)), np.zeros(2 * f.n),
                   jac=True, method="SLSQP", options={"ftol": 1e-15, "maxiter": 500},
                   constraints=({"type": "ineq", "fun": lambda x: h - f.g_u @ x, "jac": lambda x: -f.g_u},))
    assert f.plan.ravel() == pytest.approx(res.x, abs=1e-6)


def test_a_second_call_is_warm_started_from_the_first():
    f = mpc(Circle())
    st = state(8.0, 5.0, 3.0)
    f.update(st)
    first = f.plan.copy()
    f.update(st)
    assert f.plan == pytest.approx(first, abs=1e-9)
    assert f.status().extra["iterations"] == 1  # the previous active set was already the right one


def test_from_a_speed_above_the_bound_it_keeps_the_acceleration_bound():
    f = mpc(Circle())
    st = state(8.0, 5.0, 3.0, u=4.0)
    f.update(st)
    extra = f.status().extra
    assert extra["solver_status"] == 1
    assert np.hypot(f.plan[:, 0], f.plan[:, 1]).max() <= PARAMS["accel_max_mps2"] + 1e-6


@pytest.mark.parametrize("horizon, step, n", [(1.0, 0.1, 10), (1.5, 0.1, 15), (1.05, 0.1, 11), (2.0, 0.25, 8)])
def test_the_horizon_is_at_least_what_was_asked_and_at_least_one_second(horizon, step, n):
    f = mpc(Helix(), horizon_s=horizon, step_s=step)
    assert f.n == n and f.horizon_s >= max(horizon, 1.0) - 1e-12
    assert Mpc.resolve_params({})["horizon_s"] >= 1.0


@pytest.mark.parametrize("bad", [{"horizon_s": 0.5}, {"step_s": 0.0}, {"accel_max_mps2": 0.0}, {"speed_max_mps": -1.0},
                                 {"weight_position": 0.0}, {"weight_acceleration": 0.0}, {"weight_velocity": -1.0},
                                 {"velocity_lead_s": 0.0}, {"max_iterations": 0}, {"horizon": 1.5},
                                 {"max_iterations": 2.5}])
def test_unknown_and_out_of_range_parameters_are_refused(bad):
    with pytest.raises(ParameterError):
        Mpc(Helix(), bad)


@pytest.mark.integration
def test_one_helix_lap_over_the_link(run_dir):
    from tools.flight import FlightConfig, fly

    m = fly(FlightConfig(follower="guidance.followers.mpc:Mpc", laps=1, start="hover", finish="hover"), run_dir)
    assert m["completed"], m.get("failure")
    # the first lap, from hover at the path start: measured 0.0254 m mean, 0.204 m max, 1.9° (2-lap flight)
    assert m["mean_distance_m"] < 0.04
    assert m["max_distance_m"] < 0.3
    assert m["mean_abs_yaw_error_deg"] < 5.0
