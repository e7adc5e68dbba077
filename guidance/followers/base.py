"""One interface for every path follower: ``reset(state)`` then ``update(state) -> setpoint``.

A follower is "state + path -> setpoint", whichever algorithm it is (STYLE: RotorPy's controller
template, mavsim's explicit messages).  Its ``output`` says which setpoint record it returns:

* ``VelocityAltitudeYaw`` — body-x/y velocity, altitude and yaw for the autopilot's Table 3 cascade
  (separated guidance and control: the geometric followers);
* ``ThrustTorque`` — total thrust and body torques that bypass the cascade (integrated guidance and
  control: Backstepping, Feedback Linearisation);
* ``PositionYaw`` — a position and yaw to hold (the cascade's position loop).

Everything is in the paper's frames (world z up, body x forward / y left / z up); ``guidance.offboard``
converts to MAVLink at the edge.  A follower declares its parameters (``parameters``, a tuple of
``guidance.parameters.Param``); the values it is built with have been checked against them.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path as FilePath
from typing import Any, ClassVar

from guidance.parameters import Param, ParameterError, read_params_file, resolve
from guidance.paths.base import Path
from quadpath_interfaces.airframe import Airframe
from quadpath_interfaces.records import PositionYaw, ThrustTorque, VehicleState, VelocityAltitudeYaw


class FollowerError(RuntimeError):
    """A follower refuses a path, a state or a parameter it cannot handle (said clearly, never a NaN)."""


class FollowerParameterError(FollowerError, ParameterError):
    """A follower's parameter is unknown, missing, mistyped or out of range."""


class FollowerOutput(Enum):
    """What a follower returns, and how it travels (DESIGN §6)."""

    VELOCITY_ALTITUDE_YAW = "velocity-altitude-yaw"  # SET_POSITION_TARGET_LOCAL_NED, BODY_NED, mask 2531
    THRUST_TORQUE = "thrust-torque"  # SET_ACTUATOR_CONTROL_TARGET group 0
    POSITION_YAW = "position-yaw"  # SET_POSITION_TARGET_LOCAL_NED, LOCAL_NED, mask 2552

    @property
    def record_type(self) -> type:
        return _RECORD_TYPES[self]


_RECORD_TYPES = {FollowerOutput.VELOCITY_ALTITUDE_YAW: VelocityAltitudeYaw,
                 FollowerOutput.THRUST_TORQUE: ThrustTorque,
                 FollowerOutput.POSITION_YAW: PositionYaw}


@dataclass(frozen=True)
class FollowerStatus:
    """What every follower publishes on ``quadpath/<vehicle>/guidance/status`` (one schema for all).

    ``gamma``: progress along the path; ``distance_m``: the follower's own distance to the path (None
    before the first update); ``gamma_vtp`` and ``yaw_ref`` where the algorithm has them; ``extra``:
    the algorithm's own internals (numbers, flags)."""

    gamma: float
    distance_m: float | None = None
    gamma_vtp: float | None = None
    yaw_ref: float | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)

    def fields(self) -> dict[str, Any]:
        """The schema's fields and the extras, flat (as published, before JSON)."""
        return {"gamma": self.gamma, "distance_m": self.distance_m, "gamma_vtp": self.gamma_vtp,
                "yaw_ref": self.yaw_ref, **self.extra}

    def __getitem__(self, key: str) -> Any:
        return self.fields()[key]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: NaN and infinities become null."""
        return {k: _json_number(v) for k, v in self.fields().items()}


def _json_number(value):
    """NaN and infinities are not JSON: they travel as null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class Follower(ABC):
    #: name on the command line and in the metrics JSON
    name: ClassVar[str]
    #: which setpoint record ``update`` returns
    output: ClassVar[FollowerOutput]
    #: the rate the follower runs at unless configured otherwise (DESIGN §4)
    default_rate_hz: ClassVar[float] = 50.0
    #: declared parameters (the ``rate_hz`` setting is added to every follower by ``schema``)
    parameters: ClassVar[tuple[Param, ...]] = ()
    #: a TOML file whose ``[common]`` and ``[<name>]`` tables give defaults (the built-ins: Table 4)
    defaults_file: ClassVar[FilePath | None] = None
    #: the follower needs the airframe (mass, inertia) the vehicle flies with
    needs_airframe: ClassVar[bool] = False

    def __init__(self, path: Path, params: Mapping[str, Any] | None = None, airframe: Airframe | None = None):
        if self.needs_airframe and airframe is None:
            raise FollowerError(f"{self.name} needs the airframe (mass, inertia) the vehicle flies with")
        self.path = path
        self.airframe = airframe
        self.params = self.resolve_params(params)
        self.rate_hz = float(self.params["rate_hz"])

    # --- parameters -----------------------------------------------------------------------------
    @classmethod
    def schema(cls) -> tuple[Param, ...]:
        own = tuple(cls.parameters)
        if any(p.name == "rate_hz" for p in own):
            return own
        return own + (Param("rate_hz", float(cls.default_rate_hz), "how often update() is called", "Hz",
                            above=0.0, maximum=1000.0),)

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """Defaults from ``defaults_file`` (its [common] keys that this follower declares, then its
        own table); the declared defaults fill the rest."""
        if cls.defaults_file is None:
            return {}
        declared = {p.name for p in cls.schema()}
        data = read_params_file(cls.defaults_file, cls.name)
        return {k: v for k, v in data.items() if k in declared}

    @classmethod
    def resolve_params(cls, given: Mapping[str, Any] | None) -> dict[str, Any]:
        try:
            return resolve(cls.schema(), given, cls.name, cls.defaults())
        except FollowerParameterError:
            raise
        except ParameterError as exc:
            raise FollowerParameterError(str(exc)) from None

    # --- the algorithm --------------------------------------------------------------------------
    @abstractmethod
    def reset(self, state: VehicleState) -> None:
        """Start (or restart) following from this state.  May raise FollowerError."""

    @abstractmethod
    def update(self, state: VehicleState) -> VelocityAltitudeYaw | ThrustTorque | PositionYaw:
        """One control step at ``state.t``."""

    @property
    @abstractmethod
    def gamma(self) -> float:
        """Progress along the path: the virtual arc the follower currently works at."""

    def status(self) -> FollowerStatus:
        """Internals worth publishing (γ, VTP, distance …) on ``quadpath/<vehicle>/guidance/status``."""
        return FollowerStatus(self.gamma)

    def variants(self) -> dict[str, str]:
        """Which reading of each paper misprint this follower runs (paper-errata.md); named in the metrics."""
        return {}
