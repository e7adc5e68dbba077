"""A horizontal figure eight, γ ∈ [0, 2π) per lap, starting at its +x tip and crossing itself at the
centre (γ = π/2, 3π/2) — the case a forward-only closest point must not get wrong (``Path.progress``).

* Gerono:    x = a cos γ,               y = a sin γ cos γ               (a lemniscate of Gerono)
* Bernoulli: x = a cos γ / (1 + sin²γ), y = a sin γ cos γ / (1 + sin²γ) (a lemniscate of Bernoulli)

``size_m`` is a, the half-width along x; the height is ``altitude_m``.  Gerono's derivatives are in
closed form; Bernoulli's p″ is the central difference of its closed-form p′ (error ~1e-10)."""

from __future__ import annotations

import math

import numpy as np

from guidance.parameters import Param
from guidance.paths.base import Path, Vec3

TWO_PI = 2.0 * math.pi
_FD_STEP = 1e-5  # rad, for Bernoulli's p″


class Lemniscate(Path):
    name = "lemniscate"
    periodic = True
    parameters = (
        Param("form", "gerono", "which figure eight", choices=("gerono", "bernoulli")),
        Param("size_m", 4.0, "a, half-width along x", "m", above=0.0, maximum=1e4),
        Param("altitude_m", 3.0, "height above home", "m", minimum=0.0, maximum=1e3),
        Param("centre", [0.0, 0.0], "[x, y] of the crossing point (paper frame)", "m", kind="floats"),
    )

    def __init__(self, form: str = "gerono", size_m: float = 4.0, altitude_m: float = 3.0, centre=(0.0, 0.0)):
        form = str(form).lower()
        if form not in ("gerono", "bernoulli"):
            raise ValueError(f"form must be gerono or bernoulli, not {form!r}")
        c = tuple(float(v) for v in centre)
        if len(c) != 2 or not all(math.isfinite(v) for v in c):
            raise ValueError(f"centre must be [x, y], not {centre!r}")
        super().__init__(0.0, TWO_PI)
        self.form = form
        self.a = float(size_m)
        self.altitude = float(altitude_m)
        self.cx, self.cy = c
        self.params = {"form": form, "size_m": self.a, "altitude_m": self.altitude, "centre": list(c)}

    @property
    def lap_gamma(self) -> float:
        return TWO_PI

    def _xy(self, g: float) -> tuple[float, float]:
        a, s, c = self.a, math.sin(g), math.cos(g)
        if self.form == "gerono":
            return a * c, a * s * c
        d = 1.0 + s * s
        return a * c / d, a * s * c / d

    def _dxy(self, g: float) -> tuple[float, float]:
        a, s, c = self.a, math.sin(g), math.cos(g)
        if self.form == "gerono":
            return -a * s, a * (c * c - s * s)
        d = 1.0 + s * s
        return -a * s * (3.0 - s * s) / (d * d), a * ((c * c - s * s) * d - 2.0 * s * s * c * c) / (d * d)

    def point(self, gamma: float) -> Vec3:
        x, y = self._xy(gamma)
        return self.cx + x, self.cy + y, self.altitude

    def tangent(self, gamma: float) -> Vec3:
        dx, dy = self._dxy(gamma)
        return dx, dy, 0.0

    def curvature(self, gamma: float) -> Vec3:
        if self.form == "gerono":
            a, s, c = self.a, math.sin(gamma), math.cos(gamma)
            return -a * c, -4.0 * a * s * c, 0.0
        (x1, y1), (x0, y0) = self._dxy(gamma + _FD_STEP), self._dxy(gamma - _FD_STEP)
        return (x1 - x0) / (2.0 * _FD_STEP), (y1 - y0) / (2.0 * _FD_STEP), 0.0

    def points(self, gammas: np.ndarray) -> np.ndarray:
        g = np.asarray(gammas, dtype=float)
        s, c = np.sin(g), np.cos(g)
        d = np.ones_like(g) if self.form == "gerono" else 1.0 + s * s
        return np.stack((self.cx + self.a * c / d, self.cy + self.a * s * c / d, np.full_like(g, self.altitude)),
                        axis=-1)
