"""3D Carrot-Chasing, Algorithm 4 of the survey (§4.5): the VTP (the carrot) is δ metres along the arc
ahead of the closest point, wherever the vehicle is."""

from __future__ import annotations

from guidance.followers.geometric import V_PATH, GeometricFollower
from guidance.parameters import Param
from guidance.paths import ClosestPoint


class CarrotChasing(GeometricFollower):
    """3D Carrot-Chasing (Algorithm 4): face the point δ along the arc past the closest point."""

    name = "carrot"
    parameters = (V_PATH, Param("carrot_arc_m", doc="δ: arc length from the closest point to the VTP (Algorithm 4)",
                                unit="m", above=0.0, maximum=50.0))

    def __init__(self, path, params=None, airframe=None):
        super().__init__(path, params, airframe)
        self.delta = float(self.params["carrot_arc_m"])  # δ

    def virtual_target(self, p, closest: ClosestPoint) -> float:
        return self.path.gamma_after_arc(closest.gamma, self.delta)  # line 4: ∫‖p′_d‖dγ = δ

    def forward_speed(self, d_vtp_xy: float, d_vtp: float) -> float:
        if d_vtp <= 1e-9:
            return 0.0
        return self.v_path * d_vtp_xy / d_vtp  # line 8: u_ref = V_path d_VTP,xy / d_VTP
