"""A path through waypoints joined by straight lines (a mission), parametrised by arc length.

γ is the distance travelled along the polyline, so ‖p′_d‖ = 1 and p″_d = 0 inside each segment;
the tangent jumps at the corners, which the geometric followers handle and the control-oriented
followers (which need a twice-differentiable path) refuse."""

from __future__ import annotations

import math

import numpy as np

from guidance.parameters import Param
from guidance.paths.base import RUN_OUT_M, ArcLengthPath, ClosestPoint, Vec3


class Polyline(ArcLengthPath):
    name = "polyline"
    parameters = (
        Param("waypoints", kind="points", doc="[[x, y, z], ...] in the paper's world frame (z up), at least two"),
        Param("extension_m", 0.0, "a straight segment past the last waypoint", "m", minimum=0.0, maximum=1e3),
    )

    def __init__(self, waypoints, extension_m: float = 0.0):
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
            raise ValueError("a polyline needs at least two 3-D waypoints")
        self.given_waypoints = [tuple(float(v) for v in w) for w in pts]
        keep = np.concatenate(([True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9))
        pts = pts[keep]
        if len(pts) < 2:
            raise ValueError("a polyline needs two distinct waypoints")
        if extension_m > 0.0:  # a straight run-out past the last waypoint gives a VTP to aim at
            last = pts[-1] - pts[-2]
            pts = np.vstack((pts, pts[-1] + last / np.linalg.norm(last) * extension_m))
        self.waypoints = pts
        seg = np.diff(pts, axis=0)
        self._seg_len = np.linalg.norm(seg, axis=1)
        self._dirs = seg / self._seg_len[:, None]
        self._cum = np.concatenate(([0.0], np.cumsum(self._seg_len)))
        self.corner_gammas = tuple(float(c) for c in self._cum)
        self.extension = float(extension_m)
        super().__init__(0.0, float(self._cum[-1]))
        self.params = {"waypoints": [list(w) for w in self.given_waypoints], "extension_m": self.extension}

    @property
    def lap_gamma(self) -> float:
        """The polyline is flown once, to its last given waypoint (the extension is to aim at)."""
        return self.gamma_end - self.extension

    def for_laps(self, laps: float) -> Polyline:
        if laps > 1.0 + 1e-9:
            raise ValueError("a polyline is flown once (laps at most 1)")
        return Polyline(self.given_waypoints, self.extension + RUN_OUT_M)

    def _segment(self, gamma: float) -> int:
        i = int(np.searchsorted(self._cum, gamma, side="right")) - 1
        return min(max(i, 0), len(self._seg_len) - 1)

    def point(self, gamma: float) -> Vec3:
        i = self._segment(gamma)
        p = self.waypoints[i] + self._dirs[i] * (self.clamp(gamma) - self._cum[i])
        return float(p[0]), float(p[1]), float(p[2])

    def tangent(self, gamma: float) -> Vec3:
        d = self._dirs[self._segment(gamma)]
        return float(d[0]), float(d[1]), float(d[2])

    def curvature(self, gamma: float) -> Vec3:
        return 0.0, 0.0, 0.0

    def points(self, gammas: np.ndarray) -> np.ndarray:
        g = np.clip(np.asarray(gammas, dtype=float), self.gamma_start, self.gamma_end)
        i = np.clip(np.searchsorted(self._cum, g, side="right") - 1, 0, len(self._seg_len) - 1)
        return self.waypoints[i] + self._dirs[i] * (g - self._cum[i])[:, None]


    def closest(self, p: Vec3, gamma_from: float | None = None, gamma_to: float | None = None) -> ClosestPoint:
        """Exact projection on every segment overlapping [gamma_from, gamma_to]; the nearest wins."""
        lo = self.gamma_start if gamma_from is None else self.clamp(gamma_from)
        hi = self.gamma_end if gamma_to is None else self.clamp(gamma_to)
        q = np.asarray(p, dtype=float)
        along = ((q - self.waypoints[:-1]) * self._dirs).sum(axis=1)
        g = np.clip(self._cum[:-1] + np.clip(along, 0.0, self._seg_len), lo, hi)
        best_g, best_d = lo, math.inf
        for gi in g[(self._cum[1:] >= lo) & (self._cum[:-1] <= hi)]:
            d = math.dist(p, self.point(float(gi)))
            if d < best_d:
                best_g, best_d = float(gi), d
        return ClosestPoint(best_g, best_d, self.point(best_g))

