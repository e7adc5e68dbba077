"""Followers that fail on purpose (tests/test_follower_faults.py): each follows its path plainly — nose
along the tangent, 0.5 m/s forward, the path's altitude — for ``after_s`` simulated seconds, then does
its one thing wrong at every call.  Written against ``guidance.api`` only, as a plugin would be."""

from __future__ import annotations

import math
import time

from guidance.api import Follower, FollowerOutput, FollowerStatus, Param, PositionYaw, VelocityAltitudeYaw, unwrap_near


class _Faulty(Follower):
    output = FollowerOutput.VELOCITY_ALTITUDE_YAW
    parameters = (Param("after_s", 2.0, "simulated s of good behaviour before the fault", "s", minimum=0.0),)

    def reset(self, state) -> None:
        self._t0 = state.t
        self._gamma = self.path.gamma_start

    def update(self, state):
        closest = self.path.progress(state.position, self._gamma)
        self._gamma = closest.gamma
        if state.t - self._t0 >= self.params["after_s"]:
            return self.fault(state)
        yaw = unwrap_near(self.path.heading(closest.gamma), state.psi)
        return VelocityAltitudeYaw(0.5, 0.0, closest.point[2], yaw)

    def fault(self, state):
        raise NotImplementedError

    @property
    def gamma(self) -> float:
        return self._gamma

    def status(self) -> FollowerStatus:
        return FollowerStatus(self._gamma)


class Raises(_Faulty):
    """Raises ValueError after after_s of following."""

    name = "faulty-raises"

    def fault(self, state):
        raise ValueError(f"deliberate fault at t={state.t:.2f} s")


class ReturnsNan(_Faulty):
    """Returns a NaN forward speed after after_s of following."""

    name = "faulty-nan"

    def fault(self, state):
        return VelocityAltitudeYaw(math.nan, 0.0, state.z, state.psi)


class WrongType(_Faulty):
    """Returns a PositionYaw although its output is velocity-altitude-yaw."""

    name = "faulty-wrong-type"

    def fault(self, state):
        return PositionYaw(state.x, state.y, state.z, state.psi)


class Hangs(_Faulty):
    """Sleeps sleep_s (wall) in update() after after_s of following: longer than any --follower-timeout."""

    name = "faulty-hangs"
    parameters = _Faulty.parameters + (Param("sleep_s", 600.0, "how long the call blocks", "s", above=0.0),)

    def fault(self, state):
        time.sleep(self.params["sleep_s"])
        return VelocityAltitudeYaw(0.0, 0.0, state.z, state.psi)
