"""A trefoil knot: three lobes in plan, rising and falling three times per lap, never crossing itself.

    x = cx + s (sin γ + 2 sin 2γ),  y = cy + s (cos γ − 2 cos 2γ),  z = h + dz sin 3γ,  s = size / 3

γ ∈ [0, 2π) per lap; paper frame (x north, y west, z up), metres.  With the defaults a lap is 17 m
of arc and the tightest turn 0.67 m in radius."""

from __future__ import annotations

import math

import numpy as np

from guidance.api import Param, Path

TWO_PI = 2.0 * math.pi


class Trefoil(Path):
    """A trefoil knot: three lobes, up and down three times a lap."""

    name = "trefoil"
    periodic = True  # p(γ) repeats every 2π: a flight of several laps extends it
    parameters = (
        Param("size_m", 2.0, "outer radius of the lobes", "m", above=0.0, maximum=100.0),
        Param("altitude_m", 3.0, "h, mean height above home", "m", minimum=1.0, maximum=100.0),
        Param("height_m", 0.15, "dz, how far it rises and falls", "m", minimum=0.0, maximum=10.0),
        Param("centre", [0.0, 0.0], "[x, y] of the centre (paper frame)", "m", kind="floats"),
    )

    def __init__(self, size_m: float = 2.0, altitude_m: float = 3.0, height_m: float = 0.15, centre=(0.0, 0.0)):
        if not size_m > 0.0:
            raise ValueError(f"size_m must be positive, not {size_m:g}")
        if altitude_m - height_m < 0.5:
            raise ValueError(f"altitude_m - height_m must leave 0.5 m above the ground, not {altitude_m - height_m:g}")
        if len(centre) != 2:
            raise ValueError(f"centre must be [x, y], not {centre!r}")
        super().__init__(0.0, TWO_PI)
        self.s = size_m / 3.0
        self.h, self.dz = float(altitude_m), float(height_m)
        self.cx, self.cy = (float(v) for v in centre)
        self.params = {"size_m": float(size_m), "altitude_m": self.h, "height_m": self.dz,
                       "centre": [self.cx, self.cy]}

    @property
    def lap_gamma(self) -> float:
        return TWO_PI

    def point(self, g: float):
        s = self.s
        return (self.cx + s * (math.sin(g) + 2.0 * math.sin(2.0 * g)),
                self.cy + s * (math.cos(g) - 2.0 * math.cos(2.0 * g)),
                self.h + self.dz * math.sin(3.0 * g))

    def tangent(self, g: float):
        s = self.s
        return (s * (math.cos(g) + 4.0 * math.cos(2.0 * g)),
                s * (-math.sin(g) + 4.0 * math.sin(2.0 * g)),
                3.0 * self.dz * math.cos(3.0 * g))

    def curvature(self, g: float):
        s = self.s
        return (s * (-math.sin(g) - 8.0 * math.sin(2.0 * g)),
                s * (-math.cos(g) + 8.0 * math.cos(2.0 * g)),
                -9.0 * self.dz * math.sin(3.0 * g))

    def points(self, gammas) -> np.ndarray:  # optional: vectorised, for the sample table
        g = np.asarray(gammas, dtype=float)
        s = self.s
        return np.stack((self.cx + s * (np.sin(g) + 2.0 * np.sin(2.0 * g)),
                         self.cy + s * (np.cos(g) - 2.0 * np.cos(2.0 * g)),
                         self.h + self.dz * np.sin(3.0 * g)), axis=-1)


def make_trefoil(size_m: float = 2.0, altitude_m: float = 3.0, height_m: float = 0.15, centre=(0.0, 0.0)) -> Trefoil:
    """The same knot from a plain function: any callable returning a Path works, its keyword defaults are
    its parameters (``--path quadpath_example.paths:make_trefoil --path-set size_m=3``).  They must be
    those the Path records in ``params``: the metrics rebuild the course with them."""
    return Trefoil(size_m, altitude_m, height_m, centre)
