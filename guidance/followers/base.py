"""One interface for every path follower: ``reset(state)`` then ``update(state) -> setpoint``.

A follower is "state + path -> setpoint", whichever algorithm it is (STYLE: RotorPy's controller
template, mavsim's explicit messages).  Geometric followers return a ``VelocityAltitudeYaw`` for the
autopilot's Table 3 cascade (separated guidance and control); control-oriented followers return a
``ThrustTorque`` that bypasses the cascade (integrated guidance and control).  Everything is in the
paper's frames; ``guidance.offboard`` converts to MAVLink at the edge.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

from guidance.paths import Path
from quadpath_interfaces.records import ThrustTorque, VehicleState, VelocityAltitudeYaw


class FollowerError(RuntimeError):
    """A follower refuses a path or a state it cannot handle (said clearly, instead of a NaN)."""


class Follower(ABC):
    #: name on the command line and in the metrics JSON
    name: ClassVar[str]
    #: "velocity" (SET_POSITION_TARGET_LOCAL_NED) or "thrust-torque" (SET_ACTUATOR_CONTROL_TARGET)
    output: ClassVar[str]
    #: the rate the follower runs at unless configured otherwise (DESIGN §4)
    default_rate_hz: ClassVar[float]

    def __init__(self, path: Path, params: dict[str, Any]):
        self.path = path
        self.params = dict(params)

    @abstractmethod
    def reset(self, state: VehicleState) -> None:
        """Start (or restart) following from this state.  May raise FollowerError."""

    @abstractmethod
    def update(self, state: VehicleState) -> VelocityAltitudeYaw | ThrustTorque:
        """One control step at ``state.t``."""

    @property
    @abstractmethod
    def gamma(self) -> float:
        """Progress along the path: the virtual arc the follower currently works at."""

    def status(self) -> dict[str, Any]:
        """Internals worth publishing (γ, VTP, distance …) on ``quadpath/<vehicle>/guidance/status``."""
        return {"gamma": self.gamma}

    def variants(self) -> dict[str, str]:
        """Which reading of each paper misprint this follower runs (paper-errata.md); named in the metrics."""
        return {}
