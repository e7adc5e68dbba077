"""Quad-Sim's motor chain (reference/quadsim-model-facts.md §2).

command % → clip to [0, 100] → 5 % cut-off → steady rpm = 80.584·% + 976.2 → first-order lag
(τ = 0.076 s, unity gain) → rpm.  The command is held between HIL exchanges (4 ms), so within a
physics step the lag has the exact solution ω(t+h) = ω_ss + (ω − ω_ss)·e^(−h/τ); the integrator uses
it at the RK4 stage times instead of integrating the lag numerically.
"""

from __future__ import annotations

import math

from quadpath_interfaces.airframe import Airframe


class MotorSet:
    """Four motors: the commanded steady speeds and the current speeds, both in rpm."""

    def __init__(self, airframe: Airframe, dt: float):
        self.airframe = airframe
        self.rpm = [0.0, 0.0, 0.0, 0.0]
        self.target_rpm = [0.0, 0.0, 0.0, 0.0]
        self.command_percent = [0.0, 0.0, 0.0, 0.0]
        tau = airframe.motor_time_constant
        self.decay_half = math.exp(-0.5 * dt / tau)  # e^(−h/2τ): the RK4 mid-stage
        self.decay_full = self.decay_half * self.decay_half

    def command(self, percent) -> None:
        """Set the four throttle commands (%); NaN or out-of-range values are clipped to [0, 100]."""
        steady = self.airframe.steady_rpm
        clean = []
        for c in percent:
            c = float(c)
            if not c >= 0.0:  # NaN or negative
                c = 0.0
            elif c > 100.0:
                c = 100.0
            clean.append(c)
        self.command_percent = clean
        self.target_rpm = [steady(c) for c in clean]

    def set_speeds(self, rpm) -> None:
        self.rpm = [float(w) for w in rpm]

    def stage_speeds(self):
        """Speeds at t, t + h/2 and t + h for one physics step of length h (exact lag solution)."""
        a, b = self.decay_half, self.decay_full
        now = self.rpm
        half = [s + (w - s) * a for w, s in zip(now, self.target_rpm)]
        end = [s + (w - s) * b for w, s in zip(now, self.target_rpm)]
        return now, half, end
