"""quadpath's public, stable surface for follower and path authors.  Import from here only: the modules
behind it may move, these names will not.

Frames and units
----------------
Everything is in the survey's frames: world x north, y west, z up (metres, origin = home); body x
forward, y left, z up; ZYX Euler angles φ, θ, ψ in radians, ψ measured from north toward west.  MAVLink
(NED/FRD) is the guidance's business at its edge; the frame helpers below do the 180° rotation about x
between the two if you need it (``flip``, ``flip_euler``, ``flip_yaw``).

A path
------
Subclass ``Path`` and give ``point(γ)``, ``tangent(γ)`` = ∂p/∂γ and ``curvature(γ)`` = ∂²p/∂γ² on
[γ_start, γ_end] (call ``Path.__init__(self, gamma_start, gamma_end)``).  The base class gives
``closest``, ``progress`` (forward-only, safe on curves that come back on themselves), ``first_at_distance``,
``arc_length``, ``gamma_after_arc``, ``heading`` from a dense sample table refined by Newton steps;
override any with a closed form.  Set ``periodic = True`` (and ``lap_gamma``) if p(γ) repeats beyond
γ_end, so a flight of several laps extends it; an open path is flown once, with a straight run-out.
Declare parameters as ``parameters = (Param(...), ...)`` matching the constructor's keywords — or
register any callable ``make_path(**params) -> Path``: its keyword defaults become its parameters.

A follower
----------
Subclass ``Follower``; set ``name``, ``output`` (a ``FollowerOutput``), ``default_rate_hz`` and
``parameters``; implement ``reset(state)``, ``update(state) -> setpoint`` and the ``gamma`` property
(progress along the path, the γ the laps are counted from).  The constructor is
``Follower(path, params, airframe)``: ``self.params`` holds every declared parameter, checked (unknown
keys and out-of-range values are refused before anything flies), ``self.rate_hz`` the call rate.

* ``update`` is called at ``rate_hz`` of *simulated* time with a ``VehicleState`` (``t`` in simulated
  seconds, position, body velocity u v w, body rates p q r, attitude φ θ ψ) and must return the record
  its ``output`` names, all fields finite:
  - ``VelocityAltitudeYaw(u, v, z, yaw)``: body-forward / body-left velocity (m/s), altitude (m),
    heading ψ (rad), flown by the autopilot's Table 3 cascade;
  - ``ThrustTorque(thrust, tau_phi, tau_theta, tau_psi)``: N along body z and N m about body axes,
    straight to the mixer (``airframe`` gives mass and inertia);
  - ``PositionYaw(x, y, z, yaw)``: a point to hold.
* Raise ``FollowerError`` to refuse a path or a state; anything else that goes wrong (another
  exception, NaN, the wrong record, a call that does not return within the guidance's
  ``--follower-timeout``) ends the flight too: the guidance says why and the autopilot's failsafe holds
  and lands the vehicle.
* ``status()`` returns a ``FollowerStatus`` (γ, distance, VTP, yaw reference, extras) for the live view.

Register it in your distribution's ``pyproject.toml``::

    [project.entry-points."quadpath.followers"]
    my-follower = "my_package.follower:MyFollower"
    [project.entry-points."quadpath.paths"]
    figure-eight = "my_package.paths:make_figure_eight"

then ``quadpath fly --follower my-follower --path figure-eight`` (or ``--follower my_package.follower:
MyFollower`` without registering).  ``quadpath list`` shows what is installed.

Your own guidance loop
----------------------
``LockstepClient`` connects to a running stack's API link, registers as its lockstep client and flies a
``step(state) -> setpoint`` function (or a Follower) on a path through the same flight plan as the
built-ins: take-off, OFFBOARD, the laps, landing; it returns the ``FlightRecord``.  ``Tolerances``
says how still the vehicle must hold at the path's start first (``fly(..., tolerances=)``);
``fly(..., start="hover")`` takes over a vehicle that starts hovering there (the fixture's
``airborne=True``) instead of taking off.
"""

from guidance.flight_plan import Tolerances
from guidance.followers.base import Follower, FollowerError, FollowerOutput, FollowerStatus
from guidance.lockstep_client import LockstepClient
from guidance.parameters import Param, ParameterError
from guidance.paths.base import ClosestPoint, Path
from guidance.registry import build_path, make_follower
from quadpath_interfaces.airframe import Airframe
from quadpath_interfaces.flight_record import FlightRecord, PathSpec
from quadpath_interfaces.frames import (
                                        body_to_world,
                                        euler_to_quaternion,
                                        flip,
                                        flip_euler,
                                        flip_yaw,
                                        quaternion_to_euler,
                                        rotation_matrix,
                                        unwrap_near,
                                        world_to_body,
                                        wrap_pi,
)
from quadpath_interfaces.records import PositionYaw, ThrustTorque, VehicleState, VelocityAltitudeYaw

__all__ = [
    # followers
    "Follower", "FollowerError", "FollowerOutput", "FollowerStatus", "Param", "ParameterError",
    # records
    "VehicleState", "VelocityAltitudeYaw", "ThrustTorque", "PositionYaw", "Airframe",
    # paths
    "Path", "ClosestPoint", "PathSpec", "build_path", "make_follower",
    # frames
    "flip", "flip_euler", "flip_yaw", "wrap_pi", "unwrap_near", "rotation_matrix", "body_to_world", "world_to_body",
    "euler_to_quaternion", "quaternion_to_euler",
    # your own loop
    "LockstepClient", "Tolerances", "FlightRecord",
]
