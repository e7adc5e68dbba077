"""The path interface every follower and every metric uses (Definition 1 of the survey).

A path is a curve p_d(γ) in the paper's world frame (z up), parametrised by the virtual arc
γ ∈ [γ_start, γ_end], with its first and second derivatives with respect to γ.  The generic searches
below (closest point, first point at a distance, arc length) work on a dense table of samples and then
refine on the continuous curve, so they are robust to far-away vehicles and fast enough for a 250 Hz
loop; concrete paths override what they can do in closed form.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

Vec3 = tuple[float, float, float]


class ClosestPoint(NamedTuple):
    gamma: float
    distance: float
    point: Vec3


class Path(ABC):
    """A parametrised curve.  Subclasses give ``point``, ``tangent`` and ``curvature``."""

    name: str = "path"

    def __init__(self, gamma_start: float, gamma_end: float, sample_spacing_m: float = 0.02):
        if not gamma_end > gamma_start:
            raise ValueError("a path needs gamma_end > gamma_start")
        self.gamma_start = float(gamma_start)
        self.gamma_end = float(gamma_end)
        self._spacing = sample_spacing_m
        self._table: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    # --- the curve --------------------------------------------------------------------------------
    @abstractmethod
    def point(self, gamma: float) -> Vec3:
        """p_d(γ)."""

    @abstractmethod
    def tangent(self, gamma: float) -> Vec3:
        """p′_d(γ) = ∂p_d/∂γ."""

    @abstractmethod
    def curvature(self, gamma: float) -> Vec3:
        """p″_d(γ) = ∂²p_d/∂γ²."""

    def points(self, gammas: np.ndarray) -> np.ndarray:
        """p_d at many γ, shape (n, 3).  Subclasses vectorise this."""
        return np.array([self.point(float(g)) for g in gammas])

    def describe(self) -> dict:
        """A JSON-friendly description from which ``guidance.paths.path_from_description`` rebuilds the path."""
        raise NotImplementedError(f"{type(self).__name__} cannot describe itself")

    @property
    def lap_gamma(self) -> float:
        """γ of one lap: the whole path unless the path repeats (the helix: one turn)."""
        return self.gamma_end - self.gamma_start

    def heading(self, gamma: float) -> float:
        """Direction of the tangent in the horizontal plane, atan2(y′, x′) (the 'path tangent angle')."""
        tx, ty, _ = self.tangent(gamma)
        return math.atan2(ty, tx)

    def clamp(self, gamma: float) -> float:
        return min(max(gamma, self.gamma_start), self.gamma_end)

    # --- arc length -------------------------------------------------------------------------------
    def arc_length(self, gamma_from: float, gamma_to: float) -> float:
        """∫ ‖p′_d‖ dγ between two parameters (signed)."""
        g, _, s = self._samples()
        return float(np.interp(gamma_to, g, s) - np.interp(gamma_from, g, s))

    def gamma_after_arc(self, gamma_from: float, length: float) -> float:
        """The γ reached by moving ``length`` metres along the arc from ``gamma_from`` (clamped)."""
        g, _, s = self._samples()
        target = float(np.interp(gamma_from, g, s)) + length
        return float(np.interp(target, s, g))

    @property
    def length(self) -> float:
        return self.arc_length(self.gamma_start, self.gamma_end)

    # --- searches ---------------------------------------------------------------------------------
    def closest(self, p: Vec3, gamma_from: float | None = None, gamma_to: float | None = None) -> ClosestPoint:
        """The global minimum of ‖p − p_d(γ)‖ over γ ∈ [gamma_from, gamma_to] (default: whole path).

        Algorithms 3–4, lines 2–3, with gamma_from = γ_prev: a forward-only search.  A coarse pass over
        the sample table finds the basin, a few Newton steps on (p_d − p)·p′_d = 0 refine it."""
        lo = self.gamma_start if gamma_from is None else self.clamp(gamma_from)
        hi = self.gamma_end if gamma_to is None else self.clamp(gamma_to)
        g, pts, _ = self._samples()
        i0 = int(np.searchsorted(g, lo, side="right")) - 1
        i1 = int(np.searchsorted(g, hi, side="left")) + 1
        i0, i1 = max(i0, 0), min(i1, len(g))
        seg = pts[i0:i1]
        d2 = ((seg - np.asarray(p)) ** 2).sum(axis=1)
        k = int(np.argmin(d2))
        guess = min(max(float(g[i0 + k]), lo), hi)
        gamma = self._refine_closest(p, guess, lo, hi)
        best = self.point(gamma)
        return ClosestPoint(gamma, _dist(p, best), best)

    def first_at_distance(self, p: Vec3, gamma_from: float, radius: float) -> float | None:
        """The first γ ≥ gamma_from where ‖p − p_d(γ)‖ reaches ``radius`` (NLGL's VTP, Algorithm 3
        line 7), or None if the rest of the path stays inside the sphere."""
        if _dist(p, self.point(gamma_from)) >= radius:
            return gamma_from
        g, pts, _ = self._samples()
        i0 = max(int(np.searchsorted(g, gamma_from, side="right")), 0)
        d2 = ((pts[i0:] - np.asarray(p)) ** 2).sum(axis=1)
        outside = np.nonzero(d2 >= radius * radius)[0]
        if len(outside) == 0:
            return None
        hi = float(g[i0 + int(outside[0])])
        lo = max(gamma_from, float(g[i0 + int(outside[0]) - 1]) if outside[0] > 0 else gamma_from)
        for _ in range(40):  # bisection on a bracket one sample wide: ~1e-12 of it
            mid = 0.5 * (lo + hi)
            if _dist(p, self.point(mid)) >= radius:
                hi = mid
            else:
                lo = mid
        return hi

    # --- internals --------------------------------------------------------------------------------
    def _refine_closest(self, p: Vec3, gamma: float, lo: float, hi: float) -> float:
        for _ in range(8):
            px, py, pz = self.point(gamma)
            tx, ty, tz = self.tangent(gamma)
            cx, cy, cz = self.curvature(gamma)
            ex, ey, ez = px - p[0], py - p[1], pz - p[2]
            f = ex * tx + ey * ty + ez * tz
            df = tx * tx + ty * ty + tz * tz + ex * cx + ey * cy + ez * cz
            if df <= 1e-12:  # not a minimum basin (e.g. a corner): keep the sampled guess
                break
            step = f / df
            new = min(max(gamma - step, lo), hi)
            if abs(new - gamma) < 1e-12:
                gamma = new
                break
            gamma = new
        return gamma

    def _samples(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(γ grid, p_d on the grid, cumulative arc length) — built once per path."""
        if self._table is None:
            probe = np.linspace(self.gamma_start, self.gamma_end, 257)
            probe_pts = self.points(probe)
            rough = float(np.linalg.norm(np.diff(probe_pts, axis=0), axis=1).sum())
            n = max(int(math.ceil(rough / self._spacing)), 64) + 1
            g = np.linspace(self.gamma_start, self.gamma_end, n)
            pts = self.points(g)
            s = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))))
            self._table = (g, pts, s)
        return self._table


def _dist(a: Vec3, b: Vec3) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
