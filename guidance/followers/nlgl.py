"""3D-NLGL, Algorithm 3 of the survey (§4.4): the VTP is the first point ahead on the path at a
Euclidean distance L from the vehicle; farther than L from the path, the VTP is the closest point."""

from __future__ import annotations

from guidance.followers.geometric import GeometricFollower
from guidance.paths import ClosestPoint


class Nlgl(GeometricFollower):
    name = "nlgl"

    def __init__(self, path, params):
        super().__init__(path, params)
        self.lookahead = float(params["lookahead_m"])  # L
        if not self.lookahead > 0.0:
            raise ValueError("NLGL needs a positive lookahead L")

    def virtual_target(self, p, closest: ClosestPoint) -> float:
        if closest.distance > self.lookahead:  # lines 4–5
            return closest.gamma
        found = self.path.first_at_distance(p, closest.gamma, self.lookahead)  # line 7
        return self.path.gamma_end if found is None else found

    def forward_speed(self, d_vtp_xy: float, d_vtp: float) -> float:
        return self.v_path * d_vtp_xy / self.lookahead  # line 11: u_ref = V_path d_VTP,xy / L
