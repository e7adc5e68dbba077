"""Look-ahead pursuit: fly at a set speed toward the path point a fixed arc length ahead of the
closest point, nose along the path there."""

from __future__ import annotations

import math

from guidance.api import Follower, FollowerOutput, FollowerStatus, Param, VelocityAltitudeYaw, unwrap_near


class Pursuit(Follower):
    """Look-ahead pursuit: fly at the path point lookahead_m of arc further on."""

    name = "example-pursuit"
    output = FollowerOutput.VELOCITY_ALTITUDE_YAW
    default_rate_hz = 50.0
    parameters = (
        Param("lookahead_m", 0.6, "arc length from the closest point to the aim point", "m", above=0.0, maximum=20.0),
        Param("speed_mps", 0.5, "horizontal speed toward the aim point", "m/s", above=0.0, maximum=5.0),
    )

    def __init__(self, path, params=None, airframe=None):
        super().__init__(path, params, airframe)  # checks params against `parameters` (and adds rate_hz)
        self.lookahead = self.params["lookahead_m"]
        self.speed = self.params["speed_mps"]
        self.reset(None)

    def reset(self, state) -> None:
        self._gamma = self.path.gamma_start
        self._distance = None
        self._aim = self.path.gamma_start
        self._yaw = None

    def update(self, state) -> VelocityAltitudeYaw:
        path = self.path
        closest = path.progress(state.position, self._gamma)  # forward only: never jumps back a lap
        self._gamma, self._distance = closest.gamma, closest.distance
        self._aim = path.gamma_after_arc(closest.gamma, self.lookahead)
        ax, ay, az = path.point(self._aim)
        self._yaw = unwrap_near(path.heading(self._aim), state.psi)
        dx, dy = ax - state.x, ay - state.y
        d = math.hypot(dx, dy)
        if d < 1e-6:
            return VelocityAltitudeYaw(0.0, 0.0, az, self._yaw)
        vx, vy = self.speed * dx / d, self.speed * dy / d  # world frame (x north, y west)
        c, s = math.cos(state.psi), math.sin(state.psi)
        return VelocityAltitudeYaw(c * vx + s * vy, -s * vx + c * vy, az, self._yaw)  # body: forward, left

    @property
    def gamma(self) -> float:
        return self._gamma

    def status(self) -> FollowerStatus:
        return FollowerStatus(self._gamma, self._distance, self._aim, self._yaw)
