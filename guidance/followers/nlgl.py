"""3D-NLGL, Algorithm 3 of the survey (§4.4): the VTP is the first point ahead on the path at a
Euclidean distance L from the vehicle; farther than L from the path, the VTP is the closest point."""

from __future__ import annotations

from guidance.followers.geometric import V_PATH, GeometricFollower
from guidance.parameters import Param
from guidance.paths import ClosestPoint


class Nlgl(GeometricFollower):
    """3D-NLGL (Algorithm 3): face the path's forward crossing of a sphere of radius L about the vehicle."""

    name = "nlgl"
    parameters = (V_PATH, Param("lookahead_m", doc="L: the sphere about the vehicle whose forward crossing with the "
                                                   "path is the VTP (Algorithm 3)", unit="m", above=0.0, maximum=50.0))

    def __init__(self, path, params=None, airframe=None):
        super().__init__(path, params, airframe)
        self.lookahead = float(self.params["lookahead_m"])  # L

    def virtual_target(self, p, closest: ClosestPoint) -> float:
        if closest.distance > self.lookahead:  # lines 4–5
            return closest.gamma
        found = self.path.first_at_distance(p, closest.gamma, self.lookahead)  # line 7
        return self.path.gamma_end if found is None else found

    def forward_speed(self, d_vtp_xy: float, d_vtp: float) -> float:
        return self.v_path * d_vtp_xy / self.lookahead  # line 11: u_ref = V_path d_VTP,xy / L
