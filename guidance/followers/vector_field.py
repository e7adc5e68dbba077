"""A 3-D vector-field follower, the survey's §3.6 ([60], [49]): the commanded velocity is a field that
converges onto the path far from it and circulates along it near it, on any Path through its
forward-only closest point, its tangent and the error direction.

Nelson et al. [60] build the field for lines and orbits from a course χ_d = χ_path − χ_∞ (2/π) atan(k e):
at a distance the vehicle heads at χ_∞ toward the path, on it along the path.  Liang & Jia [49] write
it for any twice-differentiable 3-D curve as the sum of a conservative part (the gradient of the
distance, which converges) and a solenoidal part (the tangent, which circulates), weighted by the
distance.  With that weighting made of Nelson's atan, and normalised so the speed is V everywhere
(the distance-vector form of Gonçalves et al. and its successors):

    γ*   = argmin_{γ ≥ γ_prev} ‖p − p_d(γ)‖             forward-only closest point (Algorithms 3–4, lines 2–3)
    D    = p_d(γ*) − p,   d = ‖D‖,   N̂ = D / d          converging direction: −∇ of the distance to the path
    T̂    = p′_d(γ_T) / ‖p′_d(γ_T)‖,  γ_T : ∫_{γ*}^{γ_T} ‖p′_d‖ dγ = V τ     circulating direction
    G(d) = (2/π) atan(k d),   H(d) = √(1 − G²)         the blend by distance ([60]'s atan, [49]'s weighting)
    v_f  = V (G N̂ + H T̂) / ‖G N̂ + H T̂‖               ‖v_f‖ = V; G → 1 far away, H → 1 on the path
                                                        (the norm is 1 when T̂ ⊥ N̂, i.e. with τ = 0)

and the setpoint for the Table 3 cascade:

    [u_ref, v_ref] = R(−ψ) v_f,xy                      the field's horizontal part in the body axes, by the
                                                        measured ψ (the rotation the cascade applies to u, v)
    z_ref = z_d(γ*)                                    the altitude the field's vertical part converges to
                                                        (its vertical component V(G N̂_z + H T̂_z) is what
                                                        the altitude loop's ramp tracking reproduces)
    ψ_ref = atan2(y′_d, x′_d)(γ*)                      yaw tangent to the path (§5), |ψ_ref − ψ| ≤ π

Near the path G ≈ (2/π) k d, so the cross-track error decays at the rate (2/π) k V.

τ, the tangent's lead.  A field evaluated at the vehicle's own closest point commands the velocity the
vehicle should have *now*; the Table 3 velocity loop (P + D on the body-axis velocities, no integral)
reaches it with a lag.  In a steady turn the body-axis velocity is constant, the D term is idle, and the
loop needs a velocity error a / (g K_p) to hold the centripetal acceleration a: a lag of
τ = 1 / (g K_p) = 0.32 s (K_p = 0.32, Table 3's u, v row).  Taking the tangent V τ of arc ahead gives
V T̂(s + Vτ) ≈ V T̂ + V² τ κ n̂: the field's rate of change along the path, fed forward over that lag.
τ = 0 is the plain field.

Parameters (one set for every path; ``--follower guidance.followers.vector_field:VectorField``), tuned
in the in-process Table 3 loop (tests/closed_loop's plant and cascade, follower at 50 Hz), then flown
over the link (report of issue 7):
* ``v_path_mps`` = 0.5: the survey's V_path (Table 4 file's [common]).
* ``field_gain`` = 4 /m: k.  Near the path the cross-track error decays at K = (2/π) k V = 1.27 /s.
  Helix, last-lap mean distance: k = 3 → 1.9 mm, 4 → 1.7 mm, 6 → 1.5 mm, 8 → 80 mm and k = 12 → 128 mm
  (a limit cycle: the cascade's lag makes K ≳ 2.3 /s unstable).  k = 4 keeps a gain margin of ~1.8.
* ``tangent_lead_s`` = 0.32 s: τ = 1/(g K_p) above.  Helix with k = 6: τ = 0 → 11.9 mm (the vehicle
  rides outside the turn), 0.32 → 1.5 mm, 0.63 (= (1/g + K_d)/K_p, the straight-line lag) → 13.0 mm
  (inside the turn).
Over the link (lockstep, ``quadpath fly``), last-lap mean / max distance: helix (2 laps) 1.7 / 1.7 mm,
circle (2) 0.15 / 0.18 mm, lemniscate (2) 13 / 53 mm, line 21 / 130 mm, waypoints 21 / 85 mm (one lap
each from hover, the start transient included).
"""

from __future__ import annotations

import math

from guidance.api import Follower, FollowerOutput, FollowerStatus, Param, VehicleState, VelocityAltitudeYaw, unwrap_near

TWO_OVER_PI = 2.0 / math.pi


class VectorField(Follower):
    """Converging (−∇ distance) plus circulating (tangent) field, blended by (2/π) atan(k d)."""

    name = "vector-field"
    output = FollowerOutput.VELOCITY_ALTITUDE_YAW
    default_rate_hz = 50.0
    parameters = (
        Param("v_path_mps", 0.5, "V: the field's speed (the survey's V_path, Table 4 file's [common])", "m/s",
              above=0.0, maximum=10.0),
        Param("field_gain", 4.0, "k: G(d) = (2/π) atan(k d) weighs convergence against circulation", "1/m",
              above=0.0, maximum=1000.0),
        Param("tangent_lead_s", 0.32, "τ: the circulating tangent is taken V τ of arc ahead (1/(g K_p), Table 3's "
              "velocity-loop lag in a turn)", "s", minimum=0.0, maximum=10.0),
    )

    def __init__(self, path, params=None, airframe=None):
        super().__init__(path, params, airframe)
        self.v_path = float(self.params["v_path_mps"])
        self.k = float(self.params["field_gain"])
        self.lead_m = self.v_path * float(self.params["tangent_lead_s"])
        self.reset(None)

    def reset(self, state: VehicleState | None) -> None:
        self.gamma_prev = self.path.gamma_start
        self._distance: float | None = None
        self._gamma_t: float | None = None
        self._yaw_ref: float | None = None
        self._extra: dict = {}

    @property
    def gamma(self) -> float:
        return self.gamma_prev

    def field(self, p, gamma_closest: float, closest_point) -> tuple[float, float, float, float]:
        """(v_f,x, v_f,y, v_f,z, G) at ``p`` whose closest point is p_d(gamma_closest)."""
        dx, dy, dz = (closest_point[0] - p[0], closest_point[1] - p[1], closest_point[2] - p[2])
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        self._gamma_t = self.path.gamma_after_arc(gamma_closest, self.lead_m) if self.lead_m > 0 else gamma_closest
        tx, ty, tz = self.path.tangent(self._gamma_t)
        t = math.sqrt(tx * tx + ty * ty + tz * tz)
        g = TWO_OVER_PI * math.atan(self.k * d)
        h = math.sqrt(max(1.0 - g * g, 0.0))
        nx, ny, nz = (dx / d, dy / d, dz / d) if d > 1e-12 else (0.0, 0.0, 0.0)
        if t > 1e-12:
            tx, ty, tz = tx / t, ty / t, tz / t
        fx, fy, fz = g * nx + h * tx, g * ny + h * ty, g * nz + h * tz
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)  # 1 unless the led tangent leans on N̂
        scale = self.v_path / norm if norm > 1e-12 else 0.0
        return scale * fx, scale * fy, scale * fz, g

    def update(self, state: VehicleState) -> VelocityAltitudeYaw:
        path = self.path
        p = (state.x, state.y, state.z)
        closest = path.progress(p, self.gamma_prev)
        g = closest.gamma
        fx, fy, fz, blend = self.field(p, g, closest.point)
        tx, ty, _ = path.tangent(g)
        heading = math.atan2(ty, tx) if math.hypot(tx, ty) > 1e-12 else state.psi
        self._yaw_ref = unwrap_near(heading, state.psi)
        c, s = math.cos(state.psi), math.sin(state.psi)
        self.gamma_prev = g
        self._distance = closest.distance
        self._extra = {"blend_g": blend, "field_x": fx, "field_y": fy, "field_z": fz}
        return VelocityAltitudeYaw(c * fx + s * fy, -s * fx + c * fy, closest.point[2], self._yaw_ref)

    def status(self) -> FollowerStatus:
        return FollowerStatus(self.gamma_prev, self._distance, self._gamma_t, self._yaw_ref, dict(self._extra))
