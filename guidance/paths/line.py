"""A straight line: p_d(γ) = start + γ d̂, γ ∈ [0, length] the arc length (‖p′_d‖ = 1, p″_d = 0)."""

from __future__ import annotations

import math

import numpy as np

from guidance.parameters import Param
from guidance.paths.base import ArcLengthPath, ClosestPoint, Vec3


class Line(ArcLengthPath):
    name = "line"
    parameters = (
        Param("start", [0.0, 0.0, 3.0], "[x, y, z] where the line begins (paper frame, z up)", "m", kind="floats"),
        Param("direction", [1.0, 1.0, 0.2], "[x, y, z] direction (any length)", kind="floats"),
        Param("length_m", 15.0, "length of the line", "m", above=0.0, maximum=1e4),
    )

    def __init__(self, start=(0.0, 0.0, 3.0), direction=(1.0, 1.0, 0.2), length_m: float = 15.0):
        start, direction = _vec3(start, "start"), _vec3(direction, "direction")
        norm = math.sqrt(sum(c * c for c in direction))
        if not norm > 1e-9:
            raise ValueError("a line needs a non-zero direction")
        super().__init__(0.0, float(length_m))
        self.start = start
        self.unit = tuple(c / norm for c in direction)
        self.params = {"start": list(start), "direction": list(direction), "length_m": float(length_m)}

    def point(self, gamma: float) -> Vec3:
        s, u = self.start, self.unit
        return s[0] + u[0] * gamma, s[1] + u[1] * gamma, s[2] + u[2] * gamma

    def tangent(self, gamma: float) -> Vec3:
        return self.unit

    def curvature(self, gamma: float) -> Vec3:
        return 0.0, 0.0, 0.0

    def points(self, gammas: np.ndarray) -> np.ndarray:
        return np.asarray(self.start) + np.outer(np.asarray(gammas, dtype=float), self.unit)


    def closest(self, p: Vec3, gamma_from: float | None = None, gamma_to: float | None = None) -> ClosestPoint:
        """The projection on the line, clamped to [gamma_from, gamma_to]."""
        lo = self.gamma_start if gamma_from is None else self.clamp(gamma_from)
        hi = self.gamma_end if gamma_to is None else self.clamp(gamma_to)
        s, u = self.start, self.unit
        along = (p[0] - s[0]) * u[0] + (p[1] - s[1]) * u[1] + (p[2] - s[2]) * u[2]
        g = min(max(along, lo), hi)
        q = self.point(g)
        return ClosestPoint(g, math.dist(p, q), q)

    def progress(self, p: Vec3, gamma_prev: float) -> ClosestPoint:
        return self.closest(p, gamma_prev)  # a line never comes back on itself


def _vec3(value, what: str) -> tuple[float, float, float]:
    v = tuple(float(c) for c in value)
    if len(v) != 3 or not all(math.isfinite(c) for c in v):
        raise ValueError(f"{what} must be three finite numbers [x, y, z], not {value!r}")
    return v
