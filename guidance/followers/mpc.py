"""A linear model predictive path follower, the survey's §3.5 ([17], [33], [56]; for multirotor path
following [62]): at every call, a finite-horizon optimal control problem over a double-integrator
model of the vehicle's horizontal motion, with speed and acceleration bounds; only its first input is
used, and the problem is solved again at the next call.

Model (per horizontal axis, zero-order hold over the step Δt; x = [p, v], input a):

    p_{k+1} = p_k + Δt v_k + ½ Δt² a_k,     v_{k+1} = v_k + Δt a_k,      k = 0 … N−1,  N Δt = horizon ≥ 1 s

so, stacked over the horizon with U = [a_0 … a_{N−1}] (both axes),

    P = 1⊗p_0 + (k Δt)⊗v_0 + S_p U,   S_p[k, j] = (k − j − ½) Δt²  (j < k)
    V = 1⊗v_0 + S_v U,                 S_v[k, j] = Δt               (j < k)

Reference: a point that moves along the path at V_path from the current progress,

    γ*  = argmin_{γ ≥ γ_prev} ‖p − p_d(γ)‖                      forward-only closest point (Algorithms 3–4)
    γ_k : ∫_{γ*}^{γ_k} ‖p′_d‖ dγ = V_path k Δt                  (``Path.gamma_after_arc``)
    r_k = p_d,xy(γ_k),   w_k = (r_{k+1} − r_{k−1}) / (2 Δt)     its position and velocity, k = 1 … N

Problem (a convex QP):

    min_U  Σ_k q_p ‖p_k − r_k‖² + q_v ‖v_k − w_k‖² + r_a ‖a_{k−1}‖²  =  ‖A U − b‖²
    s.t.   ‖a_k‖ ≤ a_max,   ‖v_{k+1}‖ ≤ v_max                      k = 0 … N−1

Solution.  A depends on the parameters only, so its pseudo-inverse is factored once; each call first
takes the unconstrained least-squares optimum U* = A⁺ b (numpy).  If that meets the bounds it is the
QP's optimum (the problem is convex).  Otherwise, in the whitened variables z = Lᵀ U (AᵀA = L Lᵀ) the
cost is ‖z − z*‖², so the QP is the least-distance program min ‖y‖ s.t. G_z y ≤ h − G_z z* (y = z − z*),
which Lawson & Hanson (Solving Least Squares Problems, ch. 23) solve exactly through one non-negative
least squares: scipy's ``nnls`` (the same LDP step SLSQP takes inside).  Only a working set of bounds
enters it — the violated ones, plus the previous call's active set (the warm start); a bound the answer
breaks joins and it is solved again.  The speed and acceleration circles are the regular octagons
inscribed in them (linear rows; never above the bound, at least 92 % of it in every direction).
``status()`` reports the solver ("lstsq" or "nnls-ldp"), its rounds (``iterations``), ``solver_status``
(0 optimal, 1 the speed bound cannot be met from the current velocity: acceleration bound only, 2 round
limit) and the solve time (``solve_us``, ``solve_us_mean``).

Output.  The double integrator's first input a_0 is turned into the velocity command

    v_ref = v + a_0 T,       [u_ref, v_ref] = R(−ψ) v_ref,xy     (measured world velocity v, measured ψ)

T = Δt is literally "the velocity the first step reaches".  The Table 3 velocity loop (P + D, no
integral) answers a velocity error e = a_0 T with an acceleration proportional to it, so T chooses how
much of the planned a_0 the cascade really produces; T = 1/(g K_p) makes it a_0 in a turn (below), so
the vehicle behaves like the model.  Altitude from the path, z_ref = z_d(γ*); yaw
tangent to the path, ψ_ref = atan2(y′_d, x′_d)(γ*) with |ψ_ref − ψ| ≤ π.

Parameters (one set for every path; ``--follower guidance.followers.mpc:Mpc``), tuned in the in-process
Table 3 loop (tests/closed_loop's plant and cascade, follower at 50 Hz), then flown over the link
(report of issue 7):
* ``v_path_mps`` = 0.5: the survey's V_path (Table 4 file's [common]).
* ``step_s`` = 0.1 s, ``horizon_s`` = 1.5 s (N = 15): a horizon longer than the closed loop's settling
  (~1 s) and 30 inputs, which the unconstrained path solves in one small matrix-vector product.
* ``weight_position`` = 1, ``weight_velocity`` = 0.3, ``weight_acceleration`` = 0.3 (only their ratios
  matter).  Helix, last-lap mean distance: r_a = 0.05 → 3.0 mm (q_v = 1: 2.3 mm), 0.2 → 3.5 mm,
  0.3 → 1.4 mm, 1.0 → 34.7 mm (too soft: it trails the moving reference, outside the turn).  Gain margin,
  checked by giving the cascade 1.56× the planned acceleration (T = 0.5 s): r_a = 0.05 rings into a
  70 mm limit cycle, r_a = 0.3 stays steady (17 mm).
* ``velocity_lead_s`` = 0.32 s: T.  In a turn the body-axis velocity is constant and the D term of the
  velocity loop idle, so the steady answer is v̇ = g K_p e: T = 1/(g K_p) = 0.32 s.  The straight-line
  value (1/g + K_d)/K_p = 0.63 s over-drives turns (helix: a 160 mm limit cycle with r_a = 0.05); T = Δt
  = 0.1 s would deliver a third of a_0 in a turn (not flown).
* ``speed_max_mps`` = 1.5 (3 V_path), ``accel_max_mps2`` = 1.5 (72 % of g tan 12°, the acceleration the
  cascade's ±12° tilt limit allows): active only in transients (the take-off hand-over, far starts).
* ``max_iterations`` = 20 working-set rounds (1–2 are typical).
Over the link (lockstep, ``quadpath fly``), last-lap mean / max distance: helix (2 laps) 1.4 / 1.4 mm,
circle (2) 2.3 / 2.3 mm, lemniscate (2) 27 / 82 mm, line 19 / 110 mm, waypoints 20 / 69 mm (one lap each
from hover, the start transient included); solve ≈ 0.1–0.3 ms unconstrained, ≈ 0.5 ms bounded.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import nnls

from guidance.api import (
    Follower,
    FollowerError,
    FollowerOutput,
    FollowerStatus,
    Param,
    VehicleState,
    VelocityAltitudeYaw,
    unwrap_near,
)

#: sides of the polygons that stand for the speed and acceleration circles (inscribed: never above the bound,
#: at least cos(π/8) = 92 % of it in every direction)
POLYGON_SIDES = 8
#: a bound counts as met within this (m/s, m/s²)
FEASIBLE_TOL = 1e-9


def least_distance(g: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    """min ‖y‖ subject to g y ≤ h, or None if no y meets it: Lawson & Hanson's LDP through NNLS —
    with E = [−gᵀ; −hᵀ] and f = [0 … 0, 1], û = argmin_{u ≥ 0} ‖E u − f‖ and y = −r_{1…n} / r_{n+1},
    r = E û − f (r = 0: infeasible)."""
    n = g.shape[1]
    if g.shape[0] == 0:
        return np.zeros(n)
    e = np.vstack((-g.T, -h[None, :]))
    f = np.zeros(n + 1)
    f[-1] = 1.0
    u, _ = nnls(e, f, maxiter=50 * e.shape[1])
    r = e @ u - f
    if abs(r[-1]) < 1e-12 or np.linalg.norm(r) < 1e-12:
        return None
    return -r[:-1] / r[-1]


def prediction_matrices(n: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(S_p, S_v) of one axis: p_k, v_k (k = 1 … n) from the inputs a_0 … a_{n−1}."""
    k = np.arange(1, n + 1)[:, None]
    j = np.arange(n)[None, :]
    below = j < k
    return np.where(below, (k - j - 0.5) * dt * dt, 0.0), np.where(below, dt, 0.0)


class Mpc(Follower):
    """Linear MPC on a horizontal double integrator, bounded speed and acceleration, solved every call."""

    name = "mpc"
    output = FollowerOutput.VELOCITY_ALTITUDE_YAW
    default_rate_hz = 50.0
    parameters = (
        Param("v_path_mps", 0.5, "V_path: speed of the reference along the path (Table 4 file's [common])", "m/s",
              above=0.0, maximum=10.0),
        Param("horizon_s", 1.5, "N Δt: prediction horizon", "s", minimum=1.0, maximum=10.0),
        Param("step_s", 0.1, "Δt: the model's step", "s", minimum=0.01, maximum=1.0),
        Param("weight_position", 1.0, "q_p: weight of the position error", "1/m²", above=0.0, maximum=1e6),
        Param("weight_velocity", 0.3, "q_v: weight of the velocity error", "s²/m²", minimum=0.0, maximum=1e6),
        Param("weight_acceleration", 0.3, "r_a: weight of the acceleration input", "s⁴/m²", above=0.0,
              maximum=1e6),
        Param("speed_max_mps", 1.5, "v_max: bound on the predicted horizontal speed", "m/s", above=0.0,
              maximum=20.0),
        Param("accel_max_mps2", 1.5, "a_max: bound on the horizontal acceleration (Table 3's ±12° tilt allows "
              "g tan 12° = 2.09)", "m/s²", above=0.0, maximum=20.0),
        Param("velocity_lead_s", 0.32, "T: velocity command v + a_0 T (Δt: the first step's velocity; 1/(g K_p): "
              "what Table 3's velocity loop turns into a_0 in a turn)", "s", above=0.0, maximum=10.0),
        Param("max_iterations", 20, "limit on the bounded solve's working-set rounds (one NNLS each)", minimum=1,
              maximum=1000),
    )

    def __init__(self, path, params=None, airframe=None):
        super().__init__(path, params, airframe)
        pr = self.params
        self.v_path = float(pr["v_path_mps"])
        self.dt = float(pr["step_s"])
        self.n = int(math.ceil(float(pr["horizon_s"]) / self.dt - 1e-9))
        self.v_max = float(pr["speed_max_mps"])
        self.a_max = float(pr["accel_max_mps2"])
        self.lead = float(pr["velocity_lead_s"])
        self.max_iter = int(pr["max_iterations"])
        n, dt = self.n, self.dt
        sp, sv = prediction_matrices(n, dt)
        eye2 = np.eye(2)
        self.s_p = np.kron(sp, eye2)  # (2n, 2n), rows [p_1x, p_1y, p_2x …], columns [a_0x, a_0y, a_1x …]
        self.s_v = np.kron(sv, eye2)
        self.k_dt = np.repeat(np.arange(1, n + 1) * dt, 2)  # p_k's dependence on v_0, per row
        self.w = (math.sqrt(float(pr["weight_position"])), math.sqrt(float(pr["weight_velocity"])),
                  math.sqrt(float(pr["weight_acceleration"])))
        self.a_matrix = np.vstack((self.w[0] * self.s_p, self.w[1] * self.s_v, self.w[2] * np.eye(2 * n)))
        self.hessian = self.a_matrix.T @ self.a_matrix
        self.pinv = np.linalg.solve(self.hessian, self.a_matrix.T)  # (AᵀA)⁻¹ Aᵀ, factored once
        chol = np.linalg.cholesky(self.hessian)  # AᵀA = L Lᵀ
        self.whiten = chol.T  # z = Lᵀ U
        self.unwhiten = np.linalg.inv(chol.T)  # U = L⁻ᵀ z
        # the bounds ‖a_k‖ ≤ a_max, ‖v_k‖ ≤ v_max as the regular polygon inscribed in each circle:
        # c_jᵀ x ≤ bound cos(π/S), c_j = [cos 2πj/S, sin 2πj/S] — linear, so the bounded problem is a QP
        angles = 2.0 * math.pi * np.arange(POLYGON_SIDES) / POLYGON_SIDES
        faces = np.stack((np.cos(angles), np.sin(angles)), axis=1)  # (S, 2)
        self.cos_half = math.cos(math.pi / POLYGON_SIDES)
        self.polygon = np.kron(np.eye(n), faces)  # (S n, 2n): every face of every step
        self.g_u = np.vstack((self.polygon, self.polygon @ self.s_v))  # G: rows on U
        self.g_z = self.g_u @ self.unwhiten  # the same rows on z
        self.h_accel = np.full(POLYGON_SIDES * n, self.a_max * self.cos_half)
        self.is_accel_row = np.arange(2 * POLYGON_SIDES * n) < POLYGON_SIDES * n
        self.reset(None)

    @property
    def horizon_s(self) -> float:
        return self.n * self.dt

    def reset(self, state: VehicleState | None) -> None:
        self.gamma_prev = self.path.gamma_start
        self._distance: float | None = None
        self._gamma_ref: float | None = None
        self._yaw_ref: float | None = None
        self._working: np.ndarray | None = None  # the last bounded solve's active bounds (its warm start)
        self.plan: np.ndarray | None = None  # the last solution, (n, 2)
        self._solve_us_sum, self._calls, self._constrained = 0.0, 0, 0
        self._extra: dict = {}

    @property
    def gamma(self) -> float:
        return self.gamma_prev

    # --- the optimisation ------------------------------------------------------------------------
    def reference(self, gamma: float) -> tuple[np.ndarray, np.ndarray]:
        """(r_1 … r_N, w_1 … w_N), horizontal, shape (N, 2) each."""
        path, step = self.path, self.v_path * self.dt
        gammas = np.array([path.gamma_after_arc(gamma, step * k) for k in range(self.n + 2)])
        pts = np.asarray(path.points(gammas), dtype=float)[:, :2]
        return pts[1:-1], (pts[2:] - pts[:-2]) / (2.0 * self.dt)

    def rhs(self, p0, v0, r: np.ndarray, w: np.ndarray) -> np.ndarray:
        """b of ‖A U − b‖² for the initial state (p0, v0) and the reference (r, w)."""
        free_p = np.tile(p0, self.n) + self.k_dt * np.tile(v0, self.n)
        free_v = np.tile(v0, self.n)
        return np.concatenate((self.w[0] * (r.ravel() - free_p), self.w[1] * (w.ravel() - free_v),
                               np.zeros(2 * self.n)))

    def bounds_rhs(self, v0) -> np.ndarray:
        """h of the bounds G U ≤ h: the acceleration polygons' rows, then the speed polygons' (which
        depend on the initial velocity)."""
        return np.concatenate((self.h_accel, self.v_max * self.cos_half - self.polygon @ np.tile(v0, self.n)))

    def solve(self, p0, v0, r: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, dict]:
        """The optimal input sequence (2N,) and how it was found (``status()`` extras)."""
        p0, v0 = np.asarray(p0, dtype=float), np.asarray(v0, dtype=float)
        u = self.pinv @ self.rhs(p0, v0, r, w)  # the unconstrained optimum
        h = self.bounds_rhs(v0)
        excess = self.g_u @ u - h
        if float(excess.max()) <= FEASIBLE_TOL:
            self._working = None
            return u, {"solver": "lstsq", "iterations": 0, "solver_status": 0, "active": False, "active_bounds": 0}
        # The bounded problem, in the whitened variables z = Lᵀ U (AᵀA = L Lᵀ) where the cost is ‖z − z*‖²:
        # the point nearest z* in the bounds' polyhedron, min ‖y‖ s.t. G_z y ≤ h − G_z z* (y = z − z*), a
        # least-distance program solved exactly with scipy's NNLS (Lawson & Hanson, ch. 23).  Only a working
        # set of bounds enters it: the violated ones, plus the previous call's active set (the warm start);
        # any bound the answer breaks joins, until none does.
        z_star = self.whiten @ u
        slack = h - self.g_z @ z_star
        work = excess > FEASIBLE_TOL
        if self._working is not None:
            work |= self._working
        status, rounds, allowed = 0, 0, np.ones_like(work)
        while True:
            rounds += 1
            y = least_distance(self.g_z[work], slack[work])
            if y is None:
                if status == 1:  # cannot happen (a = 0 meets the acceleration bound); refuse, never fly garbage
                    raise FollowerError("the MPC's acceleration bound has no feasible input")
                status, allowed = 1, self.is_accel_row  # the speed bound cannot be met from this velocity
                work &= allowed
                continue
            broken = (self.g_z @ y - slack > FEASIBLE_TOL) & allowed & ~work
            if not broken.any():
                break
            if rounds >= self.max_iter:
                status = 2
                break
            work |= broken
        z = z_star + y
        x = self.unwhiten @ z
        active = work & (np.abs(self.g_z @ y - slack) <= 1e-7)
        self._working = active
        return x, {"solver": "nnls-ldp", "iterations": rounds, "solver_status": status, "active": True,
                   "active_bounds": int(active.sum())}

    # --- one call ---------------------------------------------------------------------------------
    def update(self, state: VehicleState) -> VelocityAltitudeYaw:
        path = self.path
        p = (state.x, state.y, state.z)
        closest = path.progress(p, self.gamma_prev)
        g = closest.gamma
        vx, vy, _ = state.world_velocity()
        r, w = self.reference(g)
        t0 = time.perf_counter()
        u, info = self.solve((state.x, state.y), (vx, vy), r, w)
        solve_us = (time.perf_counter() - t0) * 1e6
        self.plan = u.reshape(-1, 2)
        ax, ay = float(u[0]), float(u[1])
        cx, cy = vx + ax * self.lead, vy + ay * self.lead
        tx, ty, _ = path.tangent(g)
        heading = math.atan2(ty, tx) if math.hypot(tx, ty) > 1e-12 else state.psi
        self._yaw_ref = unwrap_near(heading, state.psi)
        c, s = math.cos(state.psi), math.sin(state.psi)
        self.gamma_prev = g
        self._distance = closest.distance
        self._gamma_ref = path.gamma_after_arc(g, self.v_path * self.dt)
        self._calls += 1
        self._solve_us_sum += solve_us
        self._constrained += int(info["active"])
        self._extra = {"solve_us": solve_us, "solve_us_mean": self._solve_us_sum / self._calls,
                       "constrained_solves": self._constrained, "accel_x": ax, "accel_y": ay, **info}
        return VelocityAltitudeYaw(c * cx + s * cy, -s * cx + c * cy, closest.point[2], self._yaw_ref)

    def status(self) -> FollowerStatus:
        return FollowerStatus(self.gamma_prev, self._distance, self._gamma_ref, self._yaw_ref, dict(self._extra))
