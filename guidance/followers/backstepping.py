"""Backstepping path follower: the survey's §4.2, Algorithm 1, eqs. (8)–(24), gains of Table 4.

An integrated guidance-and-control law (IGC): state + path -> total thrust and body torques, no inner
loop.  It is the controller of the survey's reference [15], written in that paper's frame: world z
*down* and body z down (thrust along −r₃, gravity +g u₃).  Algorithm 1 line 1 gets there from the
survey's frames (world z up, body x fwd / y left / z up) by a 180° rotation about x — negate y and z
of every vector, R(φ, −θ, −ψ) — and line 22 rotates the torques back.  Thrust is a magnitude and
stays as it is.

Per call (Algorithm 1, numbered as the paper's lines):
  1   state into the frame of [15]; the path p_d, p′_d, p″_d too (errata 1)
  2–6 e₁ (eq. 8), ė₁, σ(e₁) (eq. 10), σ̇(e₁) (analytic Jacobian), e₂ (eq. 9)
  7–9 timing law γ̈ (eqs. 20–21, with γ̇_d = V_path/A of eq. 45), p̈_d
  10–12 T_d, r₃d, T (eqs. 11–13)
  13–14 ë₁, ė₂
  15–17 R_d (eq. 18), Ṙ_d (eq. 23), ω_d = vee(R_dᵀ Ṙ_d) (eq. 24)
  18–21 yaw PD ω̇₃c (eq. 19), e₄ (eq. 15), ω̇_c (eq. 16), τ (eq. 17)
  22  torques back to the survey's body frame
γ and γ̇ are the controller's own states: γ̈ is integrated twice, held constant between calls (the
step is the time between calls, from ``state.t``).  Ṫ_d, ṙ₃d and ω̇_d come from the first-order
derivative filters of Fig. 3 (x̂̇ = k_f (x − x̂), estimate k_f (x − x̂), x̂(0) = x(0)); the law uses
the raw T_d, r₃d, ω_d and only their derivatives from the filters (errata 6).  The filters are
discretised exactly for an input moving linearly between calls (first-order hold), so they are stable
at any call rate and unbiased on ramps.

Misprints (reference/paper-errata.md).  Each has a ``"consistent"`` reading (the default) and the
``"printed"`` one, chosen by a parameter of the same name and reported by ``variants()``:

``path_frame`` (errata 1)
    consistent: p_d, p′_d, p″_d are rotated into the frame of [15] with the state.  printed: the path
    is used as given, so the law tracks the helix's mirror image (x, −y, −z) — below the ground.
``r1d_sign`` (errata 2)
    consistent: r₁d = −S(r₃d)² p′_d / ‖·‖ (eq. 18), the tangent projected perpendicular to r₃d, so
    r₁d × r₂d = r₃d.  printed: Algorithm 1 line 15 without the minus: det R_d = −1, a reflection.
    Then R_d ω_d, the desired angular velocity in the world, comes out reversed, so it flies as the
    printed ``omega_vee`` does (the same ~2° yaw offset).
``omega_vee`` (errata 3)
    consistent: ω_d = [S₃₂, S₁₃, S₂₁] of S(ω_d) = R_dᵀ Ṙ_d, for S(x) y = x × y.  printed: line 17's
    [S₂₃, S₃₁, S₁₂] = −ω_d; it still flies, with a steady ~2° yaw offset: the yaw PD of eq. (19)
    fights the reversed feed-forward.
``timing_law`` (errata 4)
    consistent: eq. (20), −k_γ σ(γ̇ − γ̇_d): γ̇ locks to γ̇_d.  printed: line 8, −k_γ σ(γ − γ̇_d),
    which regulates γ itself to the number γ̇_d, so the virtual point stops near the start.
``yaw_feedforward`` (errata 5)
    consistent ("once"): the yaw axis of ω̇_c is ω̇₃c of eq. (19) alone, which already carries ω̇₃d;
    the feed-forward d/dt(Rᵀ R_d ω_d) of eq. (16) only acts on roll and pitch (this is what eq. (16)'s
    derivation gives: it solves S(u₃) ω̇ = …, which fixes only the first two components).
    printed ("twice"): eq. (16) as printed adds the full feed-forward on top of ω̇₃c.
The scalar sigmoid of the timing law is eq. (10)'s shape, σ(x) = p_max x / (1 + |x|) (errata 4;
p_max = 1 in Table 4, so it is x / (1 + |x|)).  Only the first row of ᵂ_TRᵀ enters eq. (20), the
unit tangent, so ξ(γ) of eq. (21) is not needed.

Plain float math on 3-tuples: numpy's per-call overhead on 3-vectors would cost several times the
whole law (one ``update`` is a few tens of µs this way; see tests/test_backstepping.py).
"""

from __future__ import annotations

import logging
import math
from typing import Any

from guidance.followers.base import Follower, FollowerError, FollowerOutput, FollowerStatus
from guidance.followers.table4 import PARAMS_FILE
from guidance.parameters import Param
from guidance.paths import Path
from quadpath_interfaces.airframe import Airframe
from quadpath_interfaces.frames import body_to_world, flip, rotation_matrix, world_to_body
from quadpath_interfaces.records import ThrustTorque, VehicleState

log = logging.getLogger(__name__)

CONSISTENT, PRINTED = "consistent", "printed"
VARIANTS = ("path_frame", "r1d_sign", "omega_vee", "timing_law", "yaw_feedforward")
GAINS = ("k1", "k2", "k3", "k4", "k_gamma", "l1", "l2", "p_max", "k_f", "v_path_mps")

Vec3 = tuple[float, float, float]
_TINY = 1e-12


# --- small vector helpers (3-tuples) -------------------------------------------------------------
def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(a: Vec3) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _cols_vec(c1: Vec3, c2: Vec3, c3: Vec3, a: Vec3) -> Vec3:
    """[c1 c2 c3] a for a matrix given by its columns."""
    return (c1[0] * a[0] + c2[0] * a[1] + c3[0] * a[2],
            c1[1] * a[0] + c2[1] * a[1] + c3[1] * a[2],
            c1[2] * a[0] + c2[2] * a[1] + c3[2] * a[2])


# --- the pieces of the law, as functions so the tests can check each against hand-derived values --
def sigmoid(x: Vec3, p_max: float) -> Vec3:
    """σ(x) = p_max x / (1 + ‖x‖), eq. (10) / Algorithm 1 line 4."""
    s = p_max / (1.0 + _norm(x))
    return x[0] * s, x[1] * s, x[2] * s


def sigmoid_rate(x: Vec3, x_dot: Vec3, p_max: float) -> Vec3:
    """σ̇ = (∂σ/∂x) ẋ, Algorithm 1 line 5 with ẋ = ė₁ = R v − ṗ_d.

    ∂σ/∂x = p_max [I / (1 + n) − x xᵀ / (n (1 + n)²)], n = ‖x‖; the second term vanishes as n → 0."""
    n = _norm(x)
    a = p_max / (1.0 + n)
    if n < _TINY:
        return x_dot[0] * a, x_dot[1] * a, x_dot[2] * a
    b = p_max * _dot(x, x_dot) / (n * (1.0 + n) ** 2)
    return x_dot[0] * a - x[0] * b, x_dot[1] * a - x[1] * b, x_dot[2] * a - x[2] * b


def scalar_sigmoid(x: float, p_max: float) -> float:
    """Eq. (10)'s shape for a scalar, used by the timing law (errata 4)."""
    return p_max * x / (1.0 + abs(x))


def desired_axes(r3d: Vec3, tangent: Vec3, r1d_sign: str = CONSISTENT) -> tuple[Vec3, Vec3, float, float]:
    """First two columns of R_d, eq. (18): r₁d = −S(r₃d)² p′_d/‖·‖, r₂d = S(r₃d) p′_d/‖·‖.

    −S(r₃d)² p′ = p′ − r₃d (r₃d·p′) for a unit r₃d.  Returns (r₁d, r₂d, ‖a‖, ‖b‖) with a, b the
    un-normalised columns; the norms are needed for Ṙ_d.  ``r1d_sign="printed"`` is line 15 (errata 2)."""
    k = _dot(r3d, tangent)
    a = (tangent[0] - r3d[0] * k, tangent[1] - r3d[1] * k, tangent[2] - r3d[2] * k)
    b = _cross(r3d, tangent)
    na, nb = _norm(a), _norm(b)
    if na < 1e-9 or nb < 1e-9:
        raise FollowerError("path tangent parallel to the desired thrust direction: eq. (18) undefined")
    sa = (1.0 if r1d_sign == CONSISTENT else -1.0) / na
    return (a[0] * sa, a[1] * sa, a[2] * sa), (b[0] / nb, b[1] / nb, b[2] / nb), na, nb


def desired_axes_rate(r3d: Vec3, r3d_dot: Vec3, tangent: Vec3, tangent_dot: Vec3,
                      r1d: Vec3, r2d: Vec3, na: float, nb: float,
                      r1d_sign: str = CONSISTENT) -> tuple[Vec3, Vec3]:
    """ṙ₁d, ṙ₂d of eq. (23): ∂R_d/∂r₃d ṙ₃d + ∂R_d/∂p′_d p″_d γ̇, analytic (tangent_dot = p″_d γ̇).

    For ĉ = x/‖x‖, ċ = (ẋ − ĉ (ĉ·ẋ)) / ‖x‖, with x = a = p′ − r₃d (r₃d·p′) and x = b = r₃d × p′;
    ``na``, ``nb`` are ‖a‖, ‖b‖ from ``desired_axes``.  The printed r₁d sign carries through."""
    k = _dot(r3d, tangent)
    k_dot = _dot(r3d_dot, tangent) + _dot(r3d, tangent_dot)
    a_dot = (tangent_dot[0] - r3d_dot[0] * k - r3d[0] * k_dot,
             tangent_dot[1] - r3d_dot[1] * k - r3d[1] * k_dot,
             tangent_dot[2] - r3d_dot[2] * k - r3d[2] * k_dot)
    c1 = _cross(r3d_dot, tangent)
    c2 = _cross(r3d, tangent_dot)
    b_dot = (c1[0] + c2[0], c1[1] + c2[1], c1[2] + c2[2])
    # ĉ(ĉ·ȧ) = r₁d (r₁d·ȧ) whichever sign r₁d has; only the ȧ term takes the sign.
    sign = 1.0 if r1d_sign == CONSISTENT else -1.0
    p1 = _dot(r1d, a_dot)
    r1d_dot = ((sign * a_dot[0] - r1d[0] * p1 * sign) / na,
               (sign * a_dot[1] - r1d[1] * p1 * sign) / na,
               (sign * a_dot[2] - r1d[2] * p1 * sign) / na)
    p2 = _dot(r2d, b_dot)
    r2d_dot = ((b_dot[0] - r2d[0] * p2) / nb, (b_dot[1] - r2d[1] * p2) / nb, (b_dot[2] - r2d[2] * p2) / nb)
    return r1d_dot, r2d_dot


def vee_of_rd_rate(r1d: Vec3, r2d: Vec3, r3d: Vec3, r1d_dot: Vec3, r2d_dot: Vec3, r3d_dot: Vec3,
                   omega_vee: str = CONSISTENT) -> Vec3:
    """ω_d from S(ω_d) = R_dᵀ Ṙ_d, eq. (24); entry (i, j) of R_dᵀ Ṙ_d is r_id · ṙ_jd.

    consistent: [S₃₂, S₁₃, S₂₁] (so S(ω) y = ω × y); printed (line 17): [S₂₃, S₃₁, S₁₂] (errata 3)."""
    if omega_vee == CONSISTENT:
        return _dot(r3d, r2d_dot), _dot(r1d, r3d_dot), _dot(r2d, r1d_dot)
    return _dot(r2d, r3d_dot), _dot(r3d, r1d_dot), _dot(r1d, r2d_dot)


class DerivativeFilter:
    """Fig. 3 for a tuple of signals: x̂̇ = k_f (x − x̂), derivative estimate k_f (x − x̂), x̂(0) = x(0).

    Discretised exactly for an input that moves linearly between two samples (first-order hold):
    stable for any k_f dt, and a ramp's slope s comes out as s (1 − e^(−k_f t)), the continuous
    filter's response, with no half-sample bias."""

    def __init__(self, k_f: float):
        self.k_f = float(k_f)
        self.estimate: list[float] | None = None  # x̂
        self._last: tuple[float, ...] = ()

    def reset(self) -> None:
        self.estimate = None  # the next sample starts the filter

    def rate(self, x: tuple[float, ...], dt: float) -> tuple[float, ...]:
        """The derivative estimate for a new sample ``x``, ``dt`` seconds after the previous one."""
        k = self.k_f
        if self.estimate is None:  # x̂(0) = x(0): the first estimate is 0
            self.estimate = list(x)
        elif dt > 0.0:
            decay = math.exp(-k * dt)
            out = []
            for xi, x0, ei in zip(x, self._last, self.estimate):
                lag = (xi - x0) / (k * dt)  # s / k_f for the slope s of this interval
                out.append(xi - lag + (ei - x0 + lag) * decay)
            self.estimate = out
        self._last = tuple(x)
        return tuple(k * (xi - ei) for xi, ei in zip(x, self.estimate))


def timing_law(gamma: float, gamma_dot: float, gamma_dot_d: float, tangent: Vec3, curvature: Vec3,
               acc_fb: Vec3, k_gamma: float, p_max: float, variant: str = CONSISTENT) -> float:
    """γ̈ of eq. (20): −k_γ σ(γ̇ − γ̇_d) + u₁ᵀ ᵂ_TRᵀ (k₁² k₂ e₂ + k₁ σ̇(e₁) − γ̇ p″_d).

    ``acc_fb`` = k₁² k₂ e₂ + k₁ σ̇(e₁).  u₁ᵀ ᵂ_TRᵀ x is the unit tangent dotted with x (eq. 21's first
    column).  ``variant="printed"`` is line 8's σ(γ − γ̇_d) (errata 4)."""
    n1 = _norm(tangent)
    if n1 < _TINY:
        raise FollowerError(f"path tangent vanishes at gamma={gamma:g}: eq. (21) undefined")
    lead = gamma_dot if variant == CONSISTENT else gamma
    along = ((acc_fb[0] - gamma_dot * curvature[0]) * tangent[0]
             + (acc_fb[1] - gamma_dot * curvature[1]) * tangent[1]
             + (acc_fb[2] - gamma_dot * curvature[2]) * tangent[2]) / n1
    return -k_gamma * scalar_sigmoid(lead - gamma_dot_d, p_max) + along


def _variant(name: str, errata: int) -> Param:
    return Param(name, CONSISTENT, f"reading of errata {errata} (module docstring)", choices=(CONSISTENT, PRINTED))


class Backstepping(Follower):
    """Backstepping (Algorithm 1): thrust and torques from a Lyapunov design on the path's virtual point.

    Parameters: Table 4's gains (defaults from table4.toml), ``v_path_mps``, and the variant switches of
    the module docstring."""

    name = "backstepping"
    output = FollowerOutput.THRUST_TORQUE
    default_rate_hz = 250.0
    defaults_file = PARAMS_FILE
    needs_airframe = True  # a wrong mass alone offsets the path by ~0.3 m per 10 % (no integral action)
    parameters = (
        Param("v_path_mps", doc="V_path: speed along the path, γ̇_d = V_path/A (eq. 45)", unit="m/s", above=0.0,
              maximum=10.0),
        Param("k1", doc="position error gain (eq. 9)", above=0.0),
        Param("k2", doc="velocity error gain (eq. 11)", above=0.0),
        Param("k3", doc="thrust-direction gain (eq. 15)", above=0.0),
        Param("k4", doc="attitude error gain (eq. 16)", above=0.0),
        Param("k_gamma", doc="timing-law gain k_γ (eq. 20)", minimum=0.0),
        Param("l1", doc="yaw PD proportional gain (eq. 19)", minimum=0.0),
        Param("l2", doc="yaw PD derivative gain (eq. 19)", minimum=0.0),
        Param("p_max", doc="sigmoid bound of eq. (10)", above=0.0),
        Param("k_f", doc="derivative-estimation filter bandwidth (Fig. 3)", unit="1/s", above=0.0),
        Param("initial_gamma_dot", math.nan, "γ̇ at reset; NaN: γ̇_d (see reset)", unit="rad/s"),
        _variant("path_frame", 1), _variant("r1d_sign", 2), _variant("omega_vee", 3), _variant("timing_law", 4),
        _variant("yaw_feedforward", 5),
    )

    def __init__(self, path: Path, params: dict[str, Any] | None, airframe: Airframe | None):
        super().__init__(path, params, airframe)
        corners = getattr(path, "corner_gammas", ())
        if len(corners) > 2:
            raise FollowerError("backstepping needs a twice-differentiable path (eqs. 8-23); "
                                f"{path.name} has corners")
        merged = self.params
        for key in GAINS:
            setattr(self, "_" + key, float(merged[key]))
        self._variants = {key: merged[key] for key in VARIANTS}
        # γ̇ at reset (rad/s); NaN: γ̇_d (see reset).  0 starts the virtual point at rest.
        self._initial_gamma_dot = float(merged["initial_gamma_dot"])
        self._m = airframe.mass
        self._g = airframe.gravity
        self._inertia = tuple(airframe.inertia)
        # Eq. (45): γ̇_d = V_path / A on the helix.  Elsewhere (no radius) the same speed along the arc:
        # V_path / ‖p′_d(γ)‖, a generalisation, evaluated as γ moves.
        radius = getattr(path, "radius", None)
        self._gamma_dot_fixed = self._v_path_mps / float(radius) if radius else None
        self._flip_path = self._variants["path_frame"] == CONSISTENT
        self._filter_thrust = DerivativeFilter(self._k_f)  # T_d
        self._filter_r3d = DerivativeFilter(self._k_f)  # r₃d
        self._filter_omega = DerivativeFilter(self._k_f)  # ω_d
        self._gamma = path.gamma_start
        self._gamma_dot = 0.0
        self._gamma_ddot = 0.0
        self._t_prev: float | None = None
        self._ready = False  # reset() seen
        self._distance = float("nan")
        self._thrust_d = float("nan")
        self._at_end = False

    # --- Follower interface ---------------------------------------------------------------------
    @property
    def gamma(self) -> float:
        return self._gamma

    def variants(self) -> dict[str, str]:
        return dict(self._variants)

    def status(self) -> FollowerStatus:
        return FollowerStatus(self._gamma, None if math.isnan(self._distance) else self._distance,
                              extra={"gamma_dot": self._gamma_dot, "gamma_ddot": self._gamma_ddot,
                                     "thrust_d_n": self._thrust_d, "at_path_end": self._at_end})

    def gamma_dot_desired(self, gamma: float | None = None) -> float:
        if self._gamma_dot_fixed is not None:
            return self._gamma_dot_fixed
        return self._v_path_mps / max(_norm(self.path.tangent(self._gamma if gamma is None else gamma)), _TINY)

    def reset(self, state: VehicleState) -> None:
        """Start at the closest point of the path, with the virtual point already at its speed.

        γ(0) = the global closest point, so e₁ starts as small as it can.  γ̇(0) = γ̇_d rather than the
        vehicle's own along-track rate: with k_γ = 50 the timing law would take γ̇ from 0 to γ̇_d in
        ~30 ms, and that γ̈ ≈ 7 rad/s² enters eq. (11) as p̈_d = p′_d γ̈ ≈ 21 m/s², a ~65° thrust-
        direction spike.  Starting at γ̇_d replaces it by a velocity error that σ bounds (0.53 m/s
        from hover).  From hover at the helix start this gives a 0.23 m worst transient instead of
        0.33 m.  Parameter ``initial_gamma_dot`` overrides it.  The derivative filters start at their
        first sample (Fig. 3, x̂(0) = x(0))."""
        _check_finite(state)
        closest = self.path.closest(state.position)
        self._gamma = closest.gamma
        g0 = self._initial_gamma_dot
        self._gamma_dot = g0 if math.isfinite(g0) else self.gamma_dot_desired(self._gamma)
        self._gamma_ddot = 0.0
        self._t_prev = None
        self._at_end = False
        self._ready = True
        for f in (self._filter_thrust, self._filter_r3d, self._filter_omega):
            f.reset()
        log.info("backstepping reset at t=%.3f: gamma=%.4f (distance %.3f m), gamma_dot=%.4f, variants %s",
                 state.t, self._gamma, closest.distance, self._gamma_dot, self._variants)

    def update(self, state: VehicleState) -> ThrustTorque:
        if not self._ready:
            raise FollowerError("backstepping: reset(state) must come before update(state)")
        _check_finite(state)
        if self._t_prev is None:
            dt = 0.0
        else:
            dt = state.t - self._t_prev
            if dt < 0.0:
                raise FollowerError(f"time went backwards ({self._t_prev} -> {state.t}); reset the follower")
        self._t_prev = state.t
        if dt > 0.0:
            self._advance(dt)
        return self._law(state, dt)

    # --- internals ------------------------------------------------------------------------------
    def _advance(self, dt: float) -> None:
        """Integrate the timing law's γ̈ twice over the last interval (γ̈ held: exact for that)."""
        g_dd = self._gamma_ddot
        self._gamma += self._gamma_dot * dt + 0.5 * g_dd * dt * dt
        self._gamma_dot += g_dd * dt
        end = self.path.gamma_end
        if self._gamma >= end:  # the path ends: hold its last point, the law brings the vehicle to rest
            if not self._at_end:
                log.info("backstepping: end of path reached (gamma=%.4f)", end)
            self._gamma, self._gamma_dot, self._at_end = end, 0.0, True

    def _law(self, s: VehicleState, dt: float) -> ThrustTorque:
        var = self._variants
        k1, k2, k3, k4 = self._k1, self._k2, self._k3, self._k4
        p_max, m, g = self._p_max, self._m, self._g
        gamma, gamma_dot = self._gamma, self._gamma_dot

        # Line 1: the state in the frame of [15] (y, z negated: a 180° rotation about x).
        pos = (s.x, -s.y, -s.z)
        vel_body = (s.u, -s.v, -s.w)
        omega = (s.p, -s.q, -s.r)
        rot = rotation_matrix(s.phi, -s.theta, -s.psi)  # R, body -> world, rows
        # ... and the path with it (errata 1).
        pd, pd1, pd2 = self.path.point(gamma), self.path.tangent(gamma), self.path.curvature(gamma)
        if self._flip_path:
            pd, pd1, pd2 = flip(*pd), flip(*pd1), flip(*pd2)

        # Line 2: ṗ_d = p′_d γ̇.
        pd_dot = (pd1[0] * gamma_dot, pd1[1] * gamma_dot, pd1[2] * gamma_dot)
        # Line 3, eq. (8): e₁ = p − p_d, ė₁ = R v − ṗ_d.
        e1 = (pos[0] - pd[0], pos[1] - pd[1], pos[2] - pd[2])
        vel = body_to_world(rot, vel_body)
        e1_dot = (vel[0] - pd_dot[0], vel[1] - pd_dot[1], vel[2] - pd_dot[2])
        # Lines 4–5, eq. (10): σ(e₁), σ̇(e₁).
        sig = sigmoid(e1, p_max)
        sig_dot = sigmoid_rate(e1, e1_dot, p_max)
        # Line 6, eq. (9): e₂ = σ(e₁) + ė₁ / k₁.
        e2 = (sig[0] + e1_dot[0] / k1, sig[1] + e1_dot[1] / k1, sig[2] + e1_dot[2] / k1)
        # k₁² k₂ e₂ + k₁ σ̇(e₁): shared by eqs. (11), (12) and (20).
        kk = k1 * k1 * k2
        acc_fb = (kk * e2[0] + k1 * sig_dot[0], kk * e2[1] + k1 * sig_dot[1], kk * e2[2] + k1 * sig_dot[2])

        # Lines 7–8, eqs. (20)–(21): the timing law.  u₁ᵀ ᵂ_TRᵀ x = (p′_d/‖p′_d‖)·x.
        gamma_dot_d = self.gamma_dot_desired(gamma)
        if self._at_end:
            gamma_ddot = 0.0
        else:
            gamma_ddot = timing_law(gamma, gamma_dot, gamma_dot_d, pd1, pd2, acc_fb, self._k_gamma, p_max,
                                    var["timing_law"])
        self._gamma_ddot = gamma_ddot
        # Line 9: p̈_d = p″_d γ̇² + p′_d γ̈.
        gd2 = gamma_dot * gamma_dot
        pd_ddot = (pd2[0] * gd2 + pd1[0] * gamma_ddot, pd2[1] * gd2 + pd1[1] * gamma_ddot,
                   pd2[2] * gd2 + pd1[2] * gamma_ddot)

        # Lines 10–11, eqs. (11)–(12): T_d and r₃d (u₃ = [0 0 1], z down in [15]).
        force = (acc_fb[0] - pd_ddot[0], acc_fb[1] - pd_ddot[1], acc_fb[2] + g - pd_ddot[2])
        nf = _norm(force)
        if nf < _TINY:
            raise FollowerError("desired thrust vanishes (free fall demanded): eq. (12) undefined")
        thrust_d = m * nf
        r3d = (force[0] / nf, force[1] / nf, force[2] / nf)
        # Line 12, eq. (13): T = r₃dᵀ r₃ T_d, r₃ = R u₃ (third column of R).
        r1 = (rot[0][0], rot[1][0], rot[2][0])
        r2 = (rot[0][1], rot[1][1], rot[2][1])
        r3 = (rot[0][2], rot[1][2], rot[2][2])
        thrust = _dot(r3d, r3) * thrust_d

        # Lines 13–14: ë₁ = −(T/m) R u₃ + g u₃ − p̈_d, ė₂ = σ̇(e₁) + ë₁ / k₁.
        tm = thrust / m
        e1_ddot = (-tm * r3[0] - pd_ddot[0], -tm * r3[1] - pd_ddot[1], -tm * r3[2] + g - pd_ddot[2])
        e2_dot = (sig_dot[0] + e1_ddot[0] / k1, sig_dot[1] + e1_ddot[1] / k1, sig_dot[2] + e1_ddot[2] / k1)

        # Fig. 3 filters: Ṫ_d and ṙ₃d from the raw values (errata 6).
        (thrust_d_dot,) = self._filter_thrust.rate((thrust_d,), dt)
        r3d_dot = self._filter_r3d.rate(r3d, dt)

        # Line 15, eq. (18): R_d = [r₁d r₂d r₃d].
        r1d, r2d, na, nb = desired_axes(r3d, pd1, var["r1d_sign"])
        # Line 16, eq. (23): Ṙ_d, with ṗ′_d = p″_d γ̇.
        pd1_dot = (pd2[0] * gamma_dot, pd2[1] * gamma_dot, pd2[2] * gamma_dot)
        r1d_dot, r2d_dot = desired_axes_rate(r3d, r3d_dot, pd1, pd1_dot, r1d, r2d, na, nb, var["r1d_sign"])
        # Line 17, eq. (24): ω_d = vee(R_dᵀ Ṙ_d) (errata 3), and ω̇_d from its filter.
        omega_d = vee_of_rd_rate(r1d, r2d, r3d, r1d_dot, r2d_dot, r3d_dot, var["omega_vee"])
        omega_d_dot = self._filter_omega.rate(omega_d, dt)

        # Line 18, eq. (19): yaw PD.  d/dt(r₂dᵀ r₁) = ṙ₂d·r₁ + r₂d·ṙ₁, ṙ₁ = R (ω × e_x) = ω₃ r₂ − ω₂ r₃.
        r1_dot = (omega[2] * r2[0] - omega[1] * r3[0], omega[2] * r2[1] - omega[1] * r3[1],
                  omega[2] * r2[2] - omega[1] * r3[2])
        heading_err = _dot(r2d, r1)
        heading_err_dot = _dot(r2d_dot, r1) + _dot(r2d, r1_dot)
        yaw_acc = (-self._l2 * (omega[2] - omega_d[2] + self._l1 * heading_err) + omega_d_dot[2]
                   - self._l1 * heading_err_dot)

        # Line 19, eq. (15): e₄.  S(u₃) x = (−x₂, x₁, 0), S(u₃)² x = (−x₁, −x₂, 0).
        b = world_to_body(rot, r3d)  # Rᵀ r₃d
        rd_omega_d = _cols_vec(r1d, r2d, r3d, omega_d)  # R_d ω_d
        q_omega_d = world_to_body(rot, rd_omega_d)  # Rᵀ R_d ω_d
        e2_body = world_to_body(rot, e2)  # Rᵀ e₂
        c = thrust_d / (m * k1)
        rel = (omega[0] - q_omega_d[0], omega[1] - q_omega_d[1])
        e4 = (k3 * b[0] - rel[1] + c * e2_body[0], k3 * b[1] + rel[0] + c * e2_body[1])  # 3rd component is 0

        # Line 20, eq. (16): ω̇_c.  Ṙᵀ x = −ω × (Rᵀ x).
        b_dot = _cross(b, omega)  # Ṙᵀ r₃d = −ω × b = b × ω
        r3d_dot_body = world_to_body(rot, r3d_dot)  # Rᵀ ṙ₃d
        e2_body_dot = _cross(e2_body, omega)  # Ṙᵀ e₂
        e2_dot_body = world_to_body(rot, e2_dot)  # Rᵀ ė₂
        ct = 1.0 / (m * k1)
        inner = tuple(  # the x, y components of the bracket of eq. (16); S(u₃)² = −diag(1, 1, 0)
            -k4 * e4[i] - b[i]
            - k3 * (b_dot[i] + r3d_dot_body[i])
            - ct * (thrust_d_dot * e2_body[i] + thrust_d * e2_body_dot[i] + thrust_d * e2_dot_body[i])
            for i in (0, 1)
        )
        # Feed-forward d/dt(Rᵀ R_d ω_d) = Ṙᵀ R_d ω_d + Rᵀ R_d ω̇_d (the Rᵀ Ṙ_d ω_d term is R_d (ω_d × ω_d) = 0).
        ff_rot = _cross(q_omega_d, omega)  # −ω × (Rᵀ R_d ω_d)
        ff_acc = world_to_body(rot, _cols_vec(r1d, r2d, r3d, omega_d_dot))
        ff = (ff_rot[0] + ff_acc[0], ff_rot[1] + ff_acc[1], ff_rot[2] + ff_acc[2])
        ff_yaw = ff[2] if var["yaw_feedforward"] == PRINTED else 0.0  # errata 5
        # −S(u₃) x = (x₂, −x₁, 0)
        omega_c_dot = (inner[1] + ff[0], -inner[0] + ff[1], ff_yaw + yaw_acc)

        # Line 21, eq. (17): τ = J ω̇_c + ω × J ω (J diagonal).
        jx, jy, jz = self._inertia
        j_omega = (jx * omega[0], jy * omega[1], jz * omega[2])
        gyro = _cross(omega, j_omega)
        tau = (jx * omega_c_dot[0] + gyro[0], jy * omega_c_dot[1] + gyro[1], jz * omega_c_dot[2] + gyro[2])

        self._distance = _norm(e1)
        self._thrust_d = thrust_d
        # Line 22: torques back to the survey's body frame; the thrust is a magnitude.
        return ThrustTorque(thrust, tau[0], -tau[1], -tau[2])


def _check_finite(state: VehicleState) -> None:
    if not state.is_finite():
        raise FollowerError(f"non-finite vehicle state: {state}")
