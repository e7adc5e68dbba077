"""One call of a follower, guarded: what every flight (a path flight, a campaign run) does per sample
while the follower has the vehicle.

The follower is third-party code as far as the flight is concerned.  Whatever it does wrong becomes a
``FollowerFault`` naming what and why — it raised, it returned the wrong record type, it returned a
non-finite setpoint, its progress γ went non-finite — so the flight can say so (STATUSTEXT, log, the
record's ``failure``) and fail safe.  A follower that does not return at all is caught by the
``CallWatchdog`` (guidance.watchdog) around each call.  Laps are counted here from γ.
"""

from __future__ import annotations

import math
import time
from contextlib import nullcontext

from guidance.followers.base import Follower, FollowerError
from guidance.watchdog import CallHung
from quadpath_interfaces.flight_record import ComputeTally
from quadpath_interfaces.records import VehicleState


class FollowerFault(RuntimeError):
    """The follower failed the flight; the message says which follower and why."""


class FollowStep:
    def __init__(self, follower: Follower, lap_gamma: float, watchdog=None):
        self.follower = follower
        self.path = follower.path
        self.lap_gamma = lap_gamma
        self.expected = follower.output.record_type
        self.watchdog = watchdog
        self.compute = ComputeTally()  # constant memory, however long the flight
        self.lap_times: list[float] = []

    def _guard(self, what: str):
        return self.watchdog.watch(f"{self.follower.name}.{what}()") if self.watchdog else nullcontext()

    def reset(self, state: VehicleState) -> None:
        name = self.follower.name
        try:
            with self._guard("reset"):
                self.follower.reset(state)
        except FollowerError as why:
            raise FollowerFault(f"{name} refused: {why}") from None
        except Exception as exc:  # the follower's own bug: said, never a traceback in the flight
            raise FollowerFault(f"{name}.reset() raised {type(exc).__name__}: {exc}") from None

    def __call__(self, state: VehicleState):
        """The follower's setpoint for this sample (raises FollowerFault)."""
        f = self.follower
        t0 = time.perf_counter_ns()
        try:
            with self._guard("update"):
                setpoint = f.update(state)
        except FollowerError as why:
            raise FollowerFault(f"{f.name} refused: {why}") from None
        except CallHung as hung:
            raise FollowerFault(f"{hung}") from None
        except Exception as exc:
            raise FollowerFault(f"{f.name}.update() raised {type(exc).__name__}: {exc}") from None
        self.compute.add(time.perf_counter_ns() - t0)
        if not isinstance(setpoint, self.expected):
            raise FollowerFault(f"{f.name}.update() returned {type(setpoint).__name__}, expected "
                                f"{self.expected.__name__} (its output is {f.output.value})")
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in setpoint):
            raise FollowerFault(f"{f.name}.update() returned a non-finite setpoint: {setpoint!r}")
        gamma = f.gamma
        if not (isinstance(gamma, (int, float)) and math.isfinite(gamma)):
            raise FollowerFault(f"{f.name}: progress gamma is {gamma!r}, not a finite number")
        start = self.path.gamma_start
        while gamma >= start + (len(self.lap_times) + 1) * self.lap_gamma - 1e-12:
            self.lap_times.append(state.t)
        return setpoint
