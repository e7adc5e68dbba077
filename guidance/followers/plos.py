"""Pure Pursuit + Line-of-Sight (PLOS), the survey's §3.4 ([45], as analysed for UAVs in [78]), in 3-D.

Pure pursuit ([9], [63]) steers toward a virtual target point (VTP) on the path; line-of-sight ([71],
[8]) steers toward the closest point.  PLOS combines them: the lateral command of [45]/[78] is

    a_lat = k1 (χ_VTP − χ) + k2 e                                                   ([78], PLOS)

with χ_VTP the line-of-sight angle from the vehicle to the VTP and e the signed cross-track error.
A quadrotor is given its course directly, so we command the course at which that law's turn rate
vanishes, χ = χ_VTP + (k2/k1) e, written with the gain ratio k_e = k2/k1 and bounded to ±90° by atan:

    γ*    = argmin_{γ ≥ γ_prev} ‖p − p_d(γ)‖            forward-only closest point (Algorithms 3–4, lines 2–3)
    γ_VTP : ∫_{γ*}^{γ_VTP} ‖p′_d‖ dγ = L               the VTP L metres of arc ahead (Algorithm 4, line 4)
    χ_VTP = atan2(y_VTP − y, x_VTP − x)                pure pursuit: the LOS angle to the VTP
    e     = (p_d(γ*) − p)_xy · n̂,  n̂ = ẑ × t̂_xy       line of sight: signed distance to the closest point,
                                                        positive when the path lies to the vehicle's left
    χ_c   = χ_VTP + atan(k_e e)                         PLOS course command
    V_xy  = V_path ‖p′_d,xy‖ / ‖p′_d‖                   V_path along the 3-D tangent, horizontal part
    [u_ref, v_ref] = R(−ψ) V_xy [cos χ_c, sin χ_c]     into the body axes by the measured ψ, the rotation
                                                        the cascade itself applies to (u, v)
    z_ref = z_d(γ*),  ψ_ref = atan2(y′_d, x′_d)(γ*)     altitude from the path (Algorithm 3, line 9); yaw
                                                        tangent to the path, as §5 asks, |ψ_ref − ψ| ≤ π

Gains.  Near a straight path χ_VTP ≈ −e/L and atan(k_e e) ≈ k_e e, so the cross-track error decays at
K = V (1/L + k_e): the pure-pursuit and line-of-sight parts add.  The Table 3 cascade's lag makes
K ≳ 2.3 /s ring into a limit cycle (L = 0.32 m with k_e = 2 /m, or L = 0.45 m with k_e = 4 /m).  In a
steady turn the velocity loop (P + D on the body-axis velocities, no integral; the D term idle when the
body-axis velocity is constant) lags by τ = 1/(g K_p) = 0.32 s, a velocity-direction lag V τ / R; the
VTP leads the tangent by L / (2R), so the vehicle settles about V (L/(2V) − τ) / (R K) inside the
turn (outside if negative) — zero at L = 2 V τ = 0.32 m, whose pure pursuit alone is already
K = 1.6 /s.  L a little longer than that, with a small line-of-sight term, keeps K = 1.5 /s (a gain
margin of ~1.6) and a few millimetres of offset.

Parameters (one set for every path; ``--follower guidance.followers.plos:Plos``), tuned in the
in-process Table 3 loop (tests/closed_loop's plant and cascade, follower at 50 Hz), then flown over the
link (report of issue 7).  Helix, last-lap mean distance:
* ``v_path_mps`` = 0.5: the survey's V_path (Table 4 file's [common]).
* ``lookahead_m`` = 0.4 m, ``cross_track_gain`` = 0.5 /m (K = 1.5 /s): 5.1 mm.  Also tried, (L, k_e) →
  distance: (0.32, 2) → 124 mm (limit cycle), (0.4, 1) → 4.4 mm (K = 1.75), (0.45, 1) → 7.1 mm,
  (0.45, 2) → 5.9 mm, (0.45, 4) → 155 mm (limit cycle), (0.5, 2) → 7.7 mm, (0.6, 2) → 12.6 mm.
Over the link (lockstep, ``quadpath fly``), last-lap mean / max distance: helix (2 laps) 5.1 / 5.2 mm,
circle (2) 4.5 / 4.5 mm, lemniscate (2) 9.8 / 55 mm, line 24 / 134 mm, waypoints 21 / 85 mm (one lap each
from hover, the start transient included).
"""

from __future__ import annotations

import math

from guidance.api import Follower, FollowerOutput, FollowerStatus, Param, VehicleState, VelocityAltitudeYaw, unwrap_near


class Plos(Follower):
    """PLOS: course toward the VTP L ahead, corrected toward the closest point by atan(k_e e)."""

    name = "plos"
    output = FollowerOutput.VELOCITY_ALTITUDE_YAW
    default_rate_hz = 50.0
    parameters = (
        Param("v_path_mps", 0.5, "V_path: speed along the path (the survey's, Table 4 file's [common])", "m/s",
              above=0.0, maximum=10.0),
        Param("lookahead_m", 0.4, "L: arc length from the closest point to the VTP (a little over 2 V τ, "
              "τ = 1/(g K_p) of Table 3's velocity loop)", "m", above=0.0, maximum=50.0),
        Param("cross_track_gain", 0.5, "k_e = k2/k1 of PLOS: course correction atan(k_e e) toward the closest "
              "point", "1/m", minimum=0.0, maximum=100.0),
    )

    def __init__(self, path, params=None, airframe=None):
        super().__init__(path, params, airframe)
        self.v_path = float(self.params["v_path_mps"])
        self.lookahead = float(self.params["lookahead_m"])
        self.k_e = float(self.params["cross_track_gain"])
        self.reset(None)

    def reset(self, state: VehicleState | None) -> None:
        self.gamma_prev = self.path.gamma_start
        self._distance: float | None = None
        self._gamma_vtp: float | None = None
        self._yaw_ref: float | None = None
        self._extra: dict = {}

    @property
    def gamma(self) -> float:
        return self.gamma_prev

    def update(self, state: VehicleState) -> VelocityAltitudeYaw:
        path = self.path
        p = (state.x, state.y, state.z)
        closest = path.progress(p, self.gamma_prev)
        g = closest.gamma
        cx, cy, cz = closest.point
        tx, ty, tz = path.tangent(g)
        t_xy = math.hypot(tx, ty)
        t_norm = math.sqrt(t_xy * t_xy + tz * tz)
        chi_path = math.atan2(ty, tx) if t_xy > 1e-12 else state.psi
        # pure pursuit: the LOS angle to the VTP
        g_vtp = path.gamma_after_arc(g, self.lookahead)
        vx, vy, _ = path.point(g_vtp)
        if math.hypot(vx - state.x, vy - state.y) > 1e-9:
            chi_vtp = math.atan2(vy - state.y, vx - state.x)
        else:  # the VTP straight above or below: along the tangent
            chi_vtp = chi_path
        # line of sight: the signed horizontal distance to the closest point (left of the tangent > 0)
        e = (-math.sin(chi_path)) * (cx - state.x) + math.cos(chi_path) * (cy - state.y)
        chi_c = chi_vtp + math.atan(self.k_e * e)
        speed_xy = self.v_path * t_xy / t_norm if t_norm > 1e-12 else 0.0
        wx, wy = speed_xy * math.cos(chi_c), speed_xy * math.sin(chi_c)
        c, s = math.cos(state.psi), math.sin(state.psi)
        self._yaw_ref = unwrap_near(chi_path, state.psi)
        self.gamma_prev = g
        self._distance, self._gamma_vtp = closest.distance, g_vtp
        self._extra = {"cross_track_m": e, "course_ref": chi_c, "los_vtp": chi_vtp}
        return VelocityAltitudeYaw(c * wx + s * wy, -s * wx + c * wy, cz, self._yaw_ref)

    def status(self) -> FollowerStatus:
        return FollowerStatus(self.gamma_prev, self._distance, self._gamma_vtp, self._yaw_ref, dict(self._extra))
