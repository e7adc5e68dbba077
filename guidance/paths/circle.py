"""A horizontal circle: p_d(γ) = [c_x + R cos γ, c_y + R sin γ, h], counter-clockwise seen from above
(as the paper's helix), γ the angle from the centre's +x axis; one lap is 2π."""

from __future__ import annotations

import math

import numpy as np

from guidance.parameters import Param
from guidance.paths.base import ClosestPoint, Path, Vec3

TWO_PI = 2.0 * math.pi


class Circle(Path):
    name = "circle"
    periodic = True
    parameters = (
        Param("centre", [0.0, 0.0], "[x, y] of the centre (paper frame)", "m", kind="floats"),
        Param("radius_m", 3.0, "R", "m", above=0.0, maximum=1e4),
        Param("altitude_m", 3.0, "h, height above home", "m", minimum=0.0, maximum=1e3),
    )

    def __init__(self, centre=(0.0, 0.0), radius_m: float = 3.0, altitude_m: float = 3.0):
        c = tuple(float(v) for v in centre)
        if len(c) != 2 or not all(math.isfinite(v) for v in c):
            raise ValueError(f"centre must be [x, y], not {centre!r}")
        super().__init__(0.0, TWO_PI)
        self.cx, self.cy = c
        self.radius = float(radius_m)
        self.altitude = float(altitude_m)
        self.params = {"centre": list(c), "radius_m": self.radius, "altitude_m": self.altitude}

    @property
    def lap_gamma(self) -> float:
        return TWO_PI

    def point(self, gamma: float) -> Vec3:
        r = self.radius
        return self.cx + r * math.cos(gamma), self.cy + r * math.sin(gamma), self.altitude

    def tangent(self, gamma: float) -> Vec3:
        r = self.radius
        return -r * math.sin(gamma), r * math.cos(gamma), 0.0

    def curvature(self, gamma: float) -> Vec3:
        r = self.radius
        return -r * math.cos(gamma), -r * math.sin(gamma), 0.0

    def points(self, gammas: np.ndarray) -> np.ndarray:
        g = np.asarray(gammas, dtype=float)
        r = self.radius
        return np.stack((self.cx + r * np.cos(g), self.cy + r * np.sin(g), np.full_like(g, self.altitude)), axis=-1)

    def heading(self, gamma: float) -> float:
        return math.atan2(math.cos(gamma), -math.sin(gamma))

    def arc_length(self, gamma_from: float, gamma_to: float) -> float:
        return self.radius * (gamma_to - gamma_from)

    def gamma_after_arc(self, gamma_from: float, length: float) -> float:
        return self.clamp(gamma_from + length / self.radius)

    def closest(self, p: Vec3, gamma_from: float | None = None, gamma_to: float | None = None) -> ClosestPoint:
        """Minima of ‖p − p_d‖² = ρ² + R² − 2Rρ cos(γ − φ) + (h − z)² sit at γ = φ + 2πk; the interval's
        ends compete with the ones inside it.  On the centre (ρ = 0) every point is as near: γ_from."""
        lo = self.gamma_start if gamma_from is None else self.clamp(gamma_from)
        hi = self.gamma_end if gamma_to is None else self.clamp(gamma_to)
        dx, dy = p[0] - self.cx, p[1] - self.cy
        phi = math.atan2(dy, dx)
        candidates = [lo, hi]
        k = math.ceil((lo - phi) / TWO_PI)
        while phi + TWO_PI * k <= hi:
            candidates.append(phi + TWO_PI * k)
            k += 1
        best = min(candidates, key=lambda g: (math.dist(p, self.point(g)), g))
        q = self.point(best)
        return ClosestPoint(best, math.dist(p, q), q)
