"""A PID as Quad-Sim wires its attitude and altitude loops: D on the measured rate, clamped integrator."""

from __future__ import annotations


class PID:
    """u = Kp·e + Ki·I − Kd·ẏ, with I = ∫e dt clamped to ±i_limit (no other anti-windup)."""

    __slots__ = ("i_limit", "integral", "kd", "ki", "kp")

    def __init__(self, kp: float, ki: float, kd: float, i_limit: float):
        self.kp, self.ki, self.kd, self.i_limit = kp, ki, kd, i_limit
        self.integral = 0.0

    def reset(self) -> None:
        self.integral = 0.0

    def update(self, error: float, measured_rate: float, dt: float) -> float:
        out = self.kp * error + self.ki * self.integral - self.kd * measured_rate
        i = self.integral + error * dt  # forward Euler: this tick's error counts from the next tick
        lim = self.i_limit
        self.integral = min(max(i, -lim), lim)
        return out
