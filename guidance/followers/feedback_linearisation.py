"""Feedback Linearisation path follower: the survey's §4.3, Algorithm 2, eqs. (25)–(43) and (46),
gains of Table 4.

An integrated guidance-and-control law (IGC, Fig. 5): state -> total thrust and body torques, no
inner loop.  The path is built into the outputs (eq. 36), so it must be a helix about the world z axis
(``guidance.paths.Helix``: radius A, climb c per radian, start height z0; the survey's eq. 44 has c = 1, z0 = 3)::

    h1 = x² + y² − A²          (→ 0: on the cylinder)
    h2 = z − f_z,  f_z = c·ϑ + z0   (→ 0: at the helix height; eq. 46 with ϑ = γ, errata 10)
    h3 = A·ϑ                   (arc of the xy projection; its rate is regulated to V_path)
    h4 = ψ                     (→ the path tangent, Algorithm 2 line 8)

ϑ is atan2(y, x) *unwrapped*: tracked across laps so h2 and h3 stay continuous (errata 10); it is
also the follower's progress ``gamma`` (the helix parameter of the closest point in the xy plane).

Per call (Algorithm 2, numbered as the paper's lines):
  –   ζ1, ζ2 advance over the time since the last call with the last u1 held (eq. 37: T = ζ1,
      ζ̇1 = ζ2, ζ̇2 = u1).  They are the controller's own integrators, started at ζ1 = m g, ζ2 = 0
      (errata 12); the step is the time between calls, from ``state.t``.
  1   world velocity R (u, v, w) (eqs. 2, 26)
  2–5 outputs, eq. (36), with the unwrapped ϑ
  6–8 references η11_ref, η12_ref = V_path, η21_ref = ϑ + π/2 taken within π of ψ
  9–11 linear states ξ, η (eq. 38), α (eq. 40), β (eq. 41) — generated code, ``fl_lie.py``, from the
      sympy derivation in ``fl_derive.py`` (Lie derivatives of the extended system eqs. 27 + 37)
  12  virtual inputs, eq. (43)
  13  u = β⁻¹ (v − α): one 4×4 solve (errata 9), Gaussian elimination with partial pivoting
  14–15 T = ζ1, τφ = u2, τθ = u3, τψ = u4
The gyroscopic torque of eq. (6) is left out of the law, as in the survey (the plant has it).

Misprints and readings (reference/paper-errata.md), chosen by a parameter of the same name and
reported by ``variants()``:

``theta_dot_row`` (errata 8) — "consistent" (default) | "printed"
    consistent: the θ̇ row of eq. (27) is q cos φ − r sin φ, the ZYX kinematics of eq. (4) that the
    plant integrates.  printed: q cos φ + r sin φ as eq. (27) prints it; the law's model then
    disagrees with the plant whenever φ ≠ 0 and r ≠ 0 (and β gains a τψ column in the position rows).
``yaw_rate_reference`` (errata 11) — "improved" (default) | "printed"
    printed: eq. (43) regulates η22 = ψ̇ to zero, v4 = K41 (η21 − η21_ref) + K42 η22.  On the helix
    ψ̇ = ϑ̇ ≠ 0, so the yaw settles at −K42 ϑ̇ / K41 ≈ −3.3° from the tangent (the survey reports 3.05°).
    improved: the yaw tracks its reference with its derivatives, v4 = η̈21_ref + K41 (η21 − η21_ref)
    + K42 (η22 − η̇21_ref), where η21_ref = ϑ + π/2 gives η̇21_ref = η12 / A (the path's turn rate
    at the vehicle) and η̈21_ref = η13 / A.  The yaw error then obeys ë = K41 e + K42 ė: no bias.
``speed_reference`` — "printed" (default) | "along-helix"   (not in the errata; a reading of line 7)
    printed: η12_ref = V_path (line 7), i.e. ḣ3 = A ϑ̇ = V_path: the xy projection moves at V_path,
    so the vehicle runs at V_path √(A² + c²) / A along the helix (0.527 m/s, lap 2πA/V_path = 37.7 s
    on the survey's helix).  along-helix: η12_ref = V_path A / √(A² + c²), so the speed along the
    3-D helix is V_path, as the geometric followers' (lap 2π√(A² + c²)/V_path = 39.7 s).
Errata 9 (eq. 42 / line 13 divide row by row) has no implementable "printed" reading: β is a full
4×4 matrix (u1, τφ and τθ each act on h1, h2 and h3), and dividing a row vector has no meaning.
So there is no ``decoupling`` variant; u is always the solution of β u = v − α.

η11_ref (line 6) is 0 with K31 = 0 (Table 4), where it has no effect.  With K31 ≠ 0 (a
generalisation) the law would pull h3 to a point moving at η12_ref from where ``reset`` found the
vehicle, which is the only meaningful reading: the printed 0 would pull it back to the start.

Refusals (``FollowerError``, never a NaN): a vehicle within ``min_axis_distance_m`` (0.1 m) of
the helix axis (h3 = A atan2(y, x) is undefined at x = y = 0, and the h2, h3 terms of α grow like
1/ρ⁴ near it; the survey's sweeps start at x = 0.5 m for this reason), a collapsed thrust state (β
is singular at ζ1 = 0), an ill-conditioned β (e.g. cos φ = 0), the Euler singularity cos θ ≈ 0
(eq. 27 has tan θ and sec θ), a non-finite state or output, a path that is not a helix about the z
axis, and time running backwards.

Plain float math: one ``update`` costs a few tens of µs (tests/test_feedback_linearisation.py).
"""

from __future__ import annotations

import logging
import math
from typing import Any

from guidance.followers.base import Follower, FollowerError, FollowerOutput, FollowerStatus
from guidance.followers.fl_lie import LIE
from guidance.followers.table4 import PARAMS_FILE
from guidance.parameters import Param
from guidance.paths import Path
from quadpath_interfaces.airframe import Airframe
from quadpath_interfaces.frames import unwrap_near
from quadpath_interfaces.records import ThrustTorque, VehicleState

log = logging.getLogger(__name__)

SECTION = "feedback-linearisation"
GAINS = ("k11", "k12", "k13", "k14", "k21", "k22", "k23", "k24", "k31", "k32", "k33", "k34", "k41", "k42")
#: variant name -> allowed readings, the first one the default
VARIANTS = {
    "theta_dot_row": ("consistent", "printed"),  # errata 8
    "yaw_rate_reference": ("improved", "printed"),  # errata 11
    "speed_reference": ("printed", "along-helix"),  # Algorithm 2 line 7
}
ERRATA = {"theta_dot_row": "8", "yaw_rate_reference": "11"}
HALF_PI = 0.5 * math.pi
TWO_PI = 2.0 * math.pi
#: β is refused when a pivot of the scaled elimination falls below this (see ``solve4``)
PIVOT_TOLERANCE = 1e-9
#: |cos θ| below this (θ within ~0.6° of ±90°) is refused: eq. (27) has tan θ and sec θ
COS_THETA_MIN = 0.01


def yaw_reference(theta_xy: float, psi: float) -> float:
    """Algorithm 2 line 8: η21_ref = h3/A + π/2 = ϑ + π/2, taken within π of ψ (|η21_ref − ψ| ≤ π)."""
    return unwrap_near(theta_xy + HALF_PI, psi)


def solve4(a, b, col_scale) -> tuple[float, float, float, float] | None:
    """x with a x = b for a 4×4 ``a`` (row tuples), or None if ``a`` is singular or ill-conditioned.

    Errata 9: u = β⁻¹ (v − α) is a matrix solve.  Rows are equilibrated (each equation divided by its
    largest entry) and columns scaled by ``col_scale`` (the physical size of each input's effect), so
    that a pivot below PIVOT_TOLERANCE means a nearly dependent set of rows, not a unit mismatch.
    Hand-written partial-pivoting elimination: about as fast as numpy.linalg.solve with its array
    conversions (~7 µs each), and it yields the conditioning check on the way."""
    rows = []
    for i in range(4):
        r = a[i]
        s0, s1, s2, s3 = r[0] * col_scale[0], r[1] * col_scale[1], r[2] * col_scale[2], r[3] * col_scale[3]
        big = max(abs(s0), abs(s1), abs(s2), abs(s3))
        if not big > 0.0 or not math.isfinite(big):
            return None
        rows.append([s0 / big, s1 / big, s2 / big, s3 / big, b[i] / big])
    for k in range(4):
        piv = max(range(k, 4), key=lambda i: abs(rows[i][k]))
        if not abs(rows[piv][k]) > PIVOT_TOLERANCE:
            return None
        if piv != k:
            rows[k], rows[piv] = rows[piv], rows[k]
        rk = rows[k]
        inv = 1.0 / rk[k]
        for i in range(k + 1, 4):
            ri = rows[i]
            f = ri[k] * inv
            if f != 0.0:
                for j in range(k + 1, 5):
                    ri[j] -= f * rk[j]
    x = [0.0, 0.0, 0.0, 0.0]
    for k in (3, 2, 1, 0):
        rk = rows[k]
        acc = rk[4]
        for j in range(k + 1, 4):
            acc -= rk[j] * x[j]
        x[k] = acc / rk[k]
    return x[0] * col_scale[0], x[1] * col_scale[1], x[2] * col_scale[2], x[3] * col_scale[3]


class FeedbackLinearisation(Follower):
    """Feedback Linearisation (Algorithm 2): thrust and torques that make the helix outputs linear."""

    name = "feedback-linearisation"
    output = FollowerOutput.THRUST_TORQUE
    default_rate_hz = 250.0
    defaults_file = PARAMS_FILE
    needs_airframe = True
    parameters = (
        Param("v_path_mps", doc="V_path: the rate of h3 (line 7)", unit="m/s", above=0.0, maximum=10.0),
        *(Param(key, doc=f"eq. (43) gain K{key[1:]}") for key in GAINS),
        Param("min_axis_distance_m", 0.1, "refuse closer to the helix axis (h3 undefined there)", "m", above=0.0),
        *(Param(key, allowed[0], f"reading (module docstring){'; errata ' + ERRATA[key] if key in ERRATA else ''}",
                choices=allowed) for key, allowed in VARIANTS.items()),
    )

    def __init__(self, path: Path, params: dict[str, Any] | None, airframe: Airframe | None):
        super().__init__(path, params, airframe)
        merged = self.params
        try:
            self._radius = float(path.radius)
            self._climb = float(path.climb)
            self._z0 = float(path.z0)
        except (AttributeError, TypeError, ValueError):
            raise FollowerError("feedback linearisation needs a helix about the z axis (eq. 36 builds a "
                                f"circular xy projection into its outputs); {path.name} is not one") from None
        if not self._radius > 0.0:
            raise FollowerError(f"feedback linearisation needs a helix radius > 0, not {self._radius}")
        self._k = {key: float(merged[key]) for key in GAINS}
        self._v_path = float(merged["v_path_mps"])
        self._min_axis = float(merged["min_axis_distance_m"])
        bad_numbers = [k for k, v in self._k.items() if not math.isfinite(v)]
        if bad_numbers:
            raise FollowerError(f"feedback linearisation needs finite gains ({bad_numbers})")
        self._variants = {key: merged[key] for key in VARIANTS}
        self._lie = LIE[self._variants["theta_dot_row"]]
        jxx, jyy, jzz = (float(j) for j in airframe.inertia)
        self._m, self._g = float(airframe.mass), float(airframe.gravity)
        self._model = (self._m, self._g, jxx, jyy, jzz, self._radius, self._climb, self._z0)
        # The physical size of each input's effect on ζ̈-level outputs at hover (column scaling of β).
        self._col_scale = (self._m, jxx / self._g, jyy / self._g, jzz)
        self._eta12_ref = self._v_path
        if self._variants["speed_reference"] == "along-helix":
            self._eta12_ref = self._v_path * self._radius / math.hypot(self._radius, self._climb)
        self._yaw_improved = self._variants["yaw_rate_reference"] == "improved"
        self._zeta_min = 0.01 * self._m * self._g
        # controller state
        self._theta_xy: float | None = None
        self._zeta1 = self._m * self._g
        self._zeta2 = 0.0
        self._u1 = 0.0
        self._t_prev: float | None = None
        self._t0 = 0.0
        self._h3_0 = 0.0
        self._last: dict[str, float] = {}
        self._position = (float("nan"),) * 3

    # --- Follower interface ---------------------------------------------------------------------
    @property
    def gamma(self) -> float:
        """Progress: the unwrapped angle ϑ = h3 / A, the helix parameter γ of the xy-closest point."""
        return self.path.gamma_start if self._theta_xy is None else self._theta_xy

    def variants(self) -> dict[str, str]:
        return dict(self._variants)

    def status(self) -> FollowerStatus:
        if self._theta_xy is None:
            return FollowerStatus(self.gamma)
        # The law has no end: it keeps circling the helix; the caller decides when to stop.
        extra = {**self._last, "at_path_end": self._theta_xy >= self.path.gamma_end}
        return FollowerStatus(self.gamma, self._helix_distance(self._position, self._theta_xy),
                              yaw_ref=self._last.get("yaw_reference"), extra=extra)

    @property
    def thrust_states(self) -> tuple[float, float]:
        """(ζ1, ζ2): the commanded thrust and its rate, the controller's own integrators (eq. 37)."""
        return self._zeta1, self._zeta2

    def reset(self, state: VehicleState) -> None:
        """Start: ζ1 = m g, ζ2 = 0 (errata 12); ϑ on the lap of the path's closest point."""
        _check_finite(state)
        self._check_axis(state.x, state.y)
        raw = math.atan2(state.y, state.x)
        closest = self.path.closest(state.position).gamma
        self._theta_xy = raw + TWO_PI * round((closest - raw) / TWO_PI)
        self._zeta1, self._zeta2, self._u1 = self._m * self._g, 0.0, 0.0
        self._t_prev = state.t
        self._t0 = state.t
        self._h3_0 = self._radius * self._theta_xy
        self._last = {}
        self._position = state.position
        log.info("feedback linearisation reset at t=%.3f: theta=%.4f rad, rho=%.3f m, variants %s",
                 state.t, self._theta_xy, math.hypot(state.x, state.y), self._variants)

    def update(self, state: VehicleState) -> ThrustTorque:
        if self._theta_xy is None:
            self.reset(state)
        _check_finite(state)
        dt = state.t - self._t_prev
        if dt < 0.0:
            raise FollowerError(f"time went backwards ({self._t_prev} -> {state.t}); reset the follower")
        if dt > 0.0:  # eq. (37): ζ̇1 = ζ2, ζ̇2 = u1, u1 held since the last call (exact)
            u1 = self._u1
            self._zeta1 += (self._zeta2 + 0.5 * u1 * dt) * dt
            self._zeta2 += u1 * dt
        self._t_prev = state.t
        zeta1, zeta2 = self._zeta1, self._zeta2
        if not zeta1 > self._zeta_min:
            raise self._refuse(f"thrust state ζ1 = {zeta1:.4g} N has collapsed: the decoupling matrix "
                               "(eq. 41) is singular at zero thrust")
        x, y, z = state.x, state.y, state.z
        self._check_axis(x, y)
        phi, theta, psi = state.phi, state.theta, state.psi
        # Line 1: world velocity = R (u, v, w), R = Rz(ψ) Ry(θ) Rx(φ) (eq. 2).
        cf, sf = math.cos(phi), math.sin(phi)
        ct, st = math.cos(theta), math.sin(theta)
        cs, ss = math.cos(psi), math.sin(psi)
        u, v, w = state.u, state.v, state.w
        uw = cs * ct * u + (cs * st * sf - ss * cf) * v + (cs * st * cf + ss * sf) * w
        vw = ss * ct * u + (ss * st * sf + cs * cf) * v + (ss * st * cf - cs * sf) * w
        ww = -st * u + ct * sf * v + ct * cf * w
        # Lines 2–5, eq. (36): the outputs, with ϑ unwrapped across laps (errata 10).
        theta_xy = unwrap_near(math.atan2(y, x), self._theta_xy)  # errata 10: ϑ unwrapped across laps
        self._theta_xy = theta_xy
        self._position = (x, y, z)
        if not abs(ct) > COS_THETA_MIN:  # eq. (27)'s tan θ and sec θ: the ZYX Euler singularity
            raise self._refuse(f"pitch θ = {theta:.4f} rad is at the Euler-angle singularity (cos θ ≈ 0)")
        # Lines 9–11: ξ, η (eq. 38), α (eq. 40), β (eq. 41).
        try:
            xi1, xi2, eta1, eta2, alpha, beta = self._lie(
                x, y, z, uw, vw, ww, state.p, state.q, state.r, phi, theta, psi, zeta1, zeta2,
                theta_xy, *self._model)
        except (ArithmeticError, ValueError) as err:
            raise self._refuse(f"Lie derivatives not computable here ({err})") from None
        a = self._radius
        k = self._k
        # Lines 6–8: references.
        eta12_ref = self._eta12_ref
        eta11_ref = self._h3_0 + eta12_ref * (state.t - self._t0)  # only used if K31 ≠ 0 (Table 4: 0)
        eta21_ref = yaw_reference(theta_xy, psi)
        # Line 12, eq. (43): virtual inputs.
        v1 = k["k11"] * xi1[0] + k["k12"] * xi1[1] + k["k13"] * xi1[2] + k["k14"] * xi1[3]
        v2 = k["k21"] * xi2[0] + k["k22"] * xi2[1] + k["k23"] * xi2[2] + k["k24"] * xi2[3]
        v3 = ((k["k31"] * (eta1[0] - eta11_ref) if k["k31"] != 0.0 else 0.0)
              + k["k32"] * (eta1[1] - eta12_ref) + k["k33"] * eta1[2] + k["k34"] * eta1[3])
        if self._yaw_improved:  # errata 11: track η21_ref = ϑ + π/2 with its rate η12/A and η13/A
            v4 = eta1[2] / a + k["k41"] * (eta2[0] - eta21_ref) + k["k42"] * (eta2[1] - eta1[1] / a)
        else:  # as printed: η22 = ψ̇ → 0
            v4 = k["k41"] * (eta2[0] - eta21_ref) + k["k42"] * eta2[1]
        # Line 13: u = β⁻¹ (v − α), one matrix solve (errata 9).
        sol = solve4(beta, (v1 - alpha[0], v2 - alpha[1], v3 - alpha[2], v4 - alpha[3]), self._col_scale)
        if sol is None:
            raise self._refuse(f"decoupling matrix β (eq. 41) is singular or ill-conditioned at "
                               f"φ={phi:.3f}, θ={theta:.3f} rad, ζ1={zeta1:.3f} N, ρ={math.hypot(x, y):.3f} m")
        u1, tau_phi, tau_theta, tau_psi = sol
        if not all(math.isfinite(c) for c in sol):
            raise self._refuse("the control law produced a non-finite input")
        self._u1 = u1
        self._last = {"h1": xi1[0], "h2": xi2[0], "h3": eta1[0], "h3_rate": eta1[1],
                      "yaw_reference": eta21_ref, "yaw_error": psi - eta21_ref, "thrust_n": zeta1,
                      "thrust_rate_nps": zeta2}
        # Lines 14–15: T = ζ1 (the integrators advance at the next call), τ = (u2, u3, u4).
        return ThrustTorque(zeta1, tau_phi, tau_theta, tau_psi)

    # --- internals ------------------------------------------------------------------------------
    def _check_axis(self, x: float, y: float) -> None:
        rho = math.hypot(x, y)
        if not rho >= self._min_axis:
            raise self._refuse(f"vehicle {rho:.3f} m from the helix axis (< {self._min_axis} m): h3 = A·atan2(y, x) "
                               "of eq. (36) is undefined at x = y = 0 and the law is singular near it")

    def _refuse(self, message: str) -> FollowerError:
        log.warning("feedback linearisation refuses: %s", message)
        return FollowerError("feedback linearisation: " + message)

    def _helix_distance(self, p, gamma: float) -> float:
        """Distance from p to the helix, by Newton steps on (p_d(γ) − p)·p′_d(γ) = 0 from γ = ϑ."""
        a, c, z0 = self._radius, self._climb, self._z0
        px, py, pz = p
        for _ in range(4):
            cg, sg = math.cos(gamma), math.sin(gamma)
            ex, ey, ez = a * cg - px, a * sg - py, c * gamma + z0 - pz
            f = -ex * a * sg + ey * a * cg + ez * c
            df = a * a + c * c - ex * a * cg - ey * a * sg
            if not df > 0.0:
                break
            gamma -= f / df
        cg, sg = math.cos(gamma), math.sin(gamma)
        return math.sqrt((a * cg - px) ** 2 + (a * sg - py) ** 2 + (c * gamma + z0 - pz) ** 2)


def _check_finite(state: VehicleState) -> None:
    if not state.is_finite():
        raise FollowerError("feedback linearisation: non-finite vehicle state")
