"""The normalisation of SET_ACTUATOR_CONTROL_TARGET group 0 (DESIGN §6, contract).

controls[0..2] = body torques τ_roll, τ_pitch, τ_yaw about FRD axes divided by the airframe's
largest torques (``Airframe.max_torques``), controls[3] = total thrust divided by the largest thrust
(four motors at 100 %).  Torques lie in [-1, 1], thrust in [0, 1]."""

from __future__ import annotations

from quadpath_interfaces.airframe import Airframe
from quadpath_interfaces.frames import flip
from quadpath_interfaces.records import ThrustTorque


def _unit(value: float) -> float:
    return min(max(value, -1.0), 1.0)


def to_controls(setpoint: ThrustTorque, airframe: Airframe) -> list[float]:
    """A paper-frame thrust/torque setpoint -> controls[0..7] (clipped to the representable range)."""
    thrust, t_roll, t_pitch, t_yaw = setpoint.to_frd()
    mr, mp, my = airframe.max_torques
    return [_unit(t_roll / mr), _unit(t_pitch / mp), _unit(t_yaw / my),
            min(max(thrust / airframe.max_thrust, 0.0), 1.0), 0.0, 0.0, 0.0, 0.0]


def from_controls(controls, airframe: Airframe) -> ThrustTorque:
    """controls[0..3] (finite) -> a paper-frame thrust/torque setpoint."""
    tr, tp, ty = (min(max(v, -1.0), 1.0) for v in controls[:3])
    thrust = min(max(controls[3], 0.0), 1.0)
    mr, mp, my = airframe.max_torques
    return ThrustTorque(thrust * airframe.max_thrust, *flip(tr * mr, tp * mp, ty * my))  # FRD -> paper body
