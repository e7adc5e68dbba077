"""Mixers: from controller outputs to the four motor commands, in % throttle.

* ``mix_corrections`` is Quad-Sim's control mixing for the Table 3 cascade (quadsim-model-facts §5):
  the PIDs output corrections in % and the mixer adds and subtracts them.
* ``ThrustTorqueAllocator`` inverts eq. (7) and the motor map, for the control-oriented followers that
  command thrust and torques directly (SET_ACTUATOR_CONTROL_TARGET, DESIGN §6).
"""

from __future__ import annotations

import math

import numpy as np

from quadpath_interfaces.airframe import Airframe


def mix_corrections(layout: str, u_z: float, u_phi: float, u_theta: float, u_psi: float) -> list[float]:
    """Quad-Sim's mixer (% in, % out, before the motor clip).  Motor order 1..4 as the airframe."""
    if layout == "+":
        return [u_z - u_theta - u_psi, u_z + u_phi + u_psi, u_z + u_theta - u_psi, u_z - u_phi + u_psi]
    return [
        u_z - u_phi - u_theta - u_psi,
        u_z + u_phi - u_theta + u_psi,
        u_z + u_phi + u_theta - u_psi,
        u_z - u_phi + u_theta + u_psi,
    ]


class ThrustTorqueAllocator:
    """(T, τφ, τθ, τψ) in the paper body frame -> motor % through the inverse of eq. (7).

    The steady rpm each motor must reach is √(ω²); the throttle is the inverse of Quad-Sim's linear
    map.  Squares that would be negative are clipped to zero and speeds below the 5 % cut-off either
    stop the motor or run it at the cut-off, whichever thrust is nearer: the vehicle cannot do better."""

    def __init__(self, airframe: Airframe):
        self.airframe = airframe
        inverse = np.linalg.inv(np.array(airframe.allocation))
        self._inverse = tuple(tuple(float(c) for c in row) for row in inverse)
        self._cutoff_rpm = airframe.steady_rpm(airframe.cutoff_percent)

    def motor_rpm_squared(self, thrust: float, tau_phi: float, tau_theta: float, tau_psi: float) -> list[float]:
        return [r[0] * thrust + r[1] * tau_phi + r[2] * tau_theta + r[3] * tau_psi for r in self._inverse]

    def percent(self, thrust: float, tau_phi: float, tau_theta: float, tau_psi: float) -> list[float]:
        af = self.airframe
        out = []
        half_cut = 0.5 * self._cutoff_rpm * self._cutoff_rpm
        for w2 in self.motor_rpm_squared(thrust, tau_phi, tau_theta, tau_psi):
            if not w2 > half_cut:  # also NaN
                out.append(0.0)
                continue
            pct = af.percent_for_rpm(math.sqrt(w2))
            out.append(min(max(pct, af.cutoff_percent), 100.0))
        return out
