"""The path interface every follower and every metric uses (Definition 1 of the survey).

A path is a curve p_d(γ) in the paper's world frame (x north, y west, z up; metres), parametrised by the
virtual arc γ ∈ [γ_start, γ_end], with its first and second derivatives with respect to γ.  The generic
searches below (closest point, forward progress, first point at a distance, arc length) work on a dense
table of samples and then refine on the continuous curve, so they are robust to far-away vehicles and
fast enough for a 250 Hz loop; concrete paths override what they can do in closed form.

A path is built from its declared parameters (``parameters``; ``params`` holds the values it was built
with) and flown for a number of laps: ``for_laps`` gives the *course* the follower sees — a periodic
path (helix, circle, lemniscate) extended to the laps plus a run-out, an open path (line, waypoints)
with a straight run-out past its end, so a look-ahead always has somewhere to aim.  ``describe`` is the
``PathSpec`` that rebuilds that course exactly (``guidance.registry.build_course``).
"""

from __future__ import annotations

import copy
import math
from abc import ABC, abstractmethod
from typing import Any, ClassVar, NamedTuple

import numpy as np

from guidance.parameters import Param
from quadpath_interfaces.flight_record import PathSpec

Vec3 = tuple[float, float, float]

#: a periodic course runs this fraction of a lap past its last lap (the helix: 1 rad, as since issue 2)
RUN_OUT_LAPS = 1.0 / (2.0 * math.pi)
#: an open course runs this far past its end, straight along its last tangent
RUN_OUT_M = 2.0
#: forward progress looks this much farther along the arc than twice the distance to the last point
PROGRESS_MARGIN_M = 0.5


class ClosestPoint(NamedTuple):
    gamma: float
    distance: float
    point: Vec3


class Path(ABC):
    """A parametrised curve.  Subclasses give ``point``, ``tangent`` and ``curvature``."""

    #: the name it is registered under (``--path NAME``)
    name: ClassVar[str] = "path"
    #: declared parameters (the keyword arguments of the constructor)
    parameters: ClassVar[tuple[Param, ...]] = ()
    #: p_d(γ) is defined beyond γ_end and repeats every ``lap_gamma`` (in x, y at least)
    periodic: ClassVar[bool] = False

    def __init__(self, gamma_start: float, gamma_end: float, sample_spacing_m: float = 0.02):
        if not gamma_end > gamma_start:
            raise ValueError("a path needs gamma_end > gamma_start")
        self.gamma_start = float(gamma_start)
        self.gamma_end = float(gamma_end)
        self._spacing = sample_spacing_m
        self._table: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.params: dict[str, Any] = {}  # the declared parameters' values (subclasses fill it)
        self.registered_as: str | None = None  # the --path reference it was built from, if not ``name``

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

    def spec(self) -> PathSpec:
        """What rebuilds this path: its registered name, its parameters and, for a periodic path, its γ end."""
        return PathSpec(self.registered_as or self.name, dict(self.params),
                        self.gamma_end if self.periodic else None)

    def describe(self) -> dict:
        """``spec()`` as JSON-friendly data (the flight record's ``path_spec``)."""
        return self.spec().to_dict()

    @property
    def lap_gamma(self) -> float:
        """γ of one lap: the whole path unless the path repeats (the helix: one turn)."""
        return self.gamma_end - self.gamma_start

    # --- courses ----------------------------------------------------------------------------------
    def with_gamma_end(self, gamma_end: float) -> Path:
        """The same curve over [γ_start, gamma_end] (periodic paths: p_d(γ) is defined beyond γ_end)."""
        if not self.periodic:
            raise ValueError(f"the {self.name} path is not periodic: it cannot be extended")
        if not gamma_end > self.gamma_start:
            raise ValueError("a path needs gamma_end > gamma_start")
        other = copy.copy(self)
        other.gamma_end = float(gamma_end)
        other._table = None
        return other

    def for_laps(self, laps: float) -> Path:
        """The course the follower flies for ``laps`` laps: the laps plus a run-out (module doc)."""
        if not laps > 0.0:
            raise ValueError("laps must be positive")
        if self.periodic:
            lap = self.lap_gamma
            return self.with_gamma_end(self.gamma_start + (laps + RUN_OUT_LAPS) * lap)
        if laps > 1.0 + 1e-9:
            raise ValueError(f"the {self.name} path is open: it is flown once (laps at most 1)")
        return RunOut(self, RUN_OUT_M)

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
    def progress(self, p: Vec3, gamma_prev: float) -> ClosestPoint:
        """Forward-only progress (Algorithms 3–4, lines 2–3, γ_prev the search's start): the closest
        point on [γ_prev, γ_prev + window].  Any point nearer than p_d(γ_prev) lies within twice that
        distance of it, so a window of 2 d(γ_prev) of arc (plus a margin) finds every nearer point the
        vehicle can be approaching — and never the other lobe of a curve that comes back on itself
        (a lemniscate's crossing, a spline's loop) while the vehicle is near the path."""
        g0 = self.clamp(gamma_prev)
        d0 = _dist(p, self.point(g0))
        hi = self.gamma_after_arc(g0, 2.0 * d0 + PROGRESS_MARGIN_M)
        return self.closest(p, g0, max(hi, g0))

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
        return self._crossing(p, radius, lo, hi)

    def _crossing(self, p: Vec3, radius: float, lo: float, hi: float) -> float:
        """The γ in [lo, hi] where ‖p − p_d(γ)‖ = radius, inside at lo, outside at hi: the Illinois
        variant of regula falsi (superlinear: a handful of curve evaluations where bisection takes 40),
        always returning a point at or outside the sphere."""
        f_lo = _dist(p, self.point(lo)) - radius
        f_hi = _dist(p, self.point(hi)) - radius
        side = 0
        for _ in range(60):
            if hi - lo <= 1e-12 * max(1.0, abs(hi)) or f_hi == 0.0:
                break
            mid = hi - f_hi * (hi - lo) / (f_hi - f_lo) if f_hi != f_lo else 0.5 * (lo + hi)
            if not lo < mid < hi:
                mid = 0.5 * (lo + hi)
            f_mid = _dist(p, self.point(mid)) - radius
            if f_mid >= 0.0:
                hi, f_hi = mid, f_mid
                if side == 1:
                    f_lo *= 0.5  # Illinois: halve the stale end, so the bracket shrinks from both sides
                side = 1
            else:
                lo, f_lo = mid, f_mid
                if side == -1:
                    f_hi *= 0.5
                side = -1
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


class ArcLengthPath(Path):
    """A path whose parameter is its arc length (‖p′_d‖ = 1): arc lengths are differences of γ."""

    def arc_length(self, gamma_from: float, gamma_to: float) -> float:
        return self.clamp(gamma_to) - self.clamp(gamma_from)

    def gamma_after_arc(self, gamma_from: float, length: float) -> float:
        return self.clamp(gamma_from + length)


# --- the course of an open path -------------------------------------------------------------------
class RunOut(Path):
    """An open path with a straight run-out past its end: the course of a line, a spline or any open
    user path (``Path.for_laps``).  Past γ_end of the inner path the curve goes on along its last
    tangent, p_d(γ) = p_end + p′_end (γ − γ_end), so p′_d is continuous and p″_d = 0 there: a look-ahead
    near the end has a point to aim at, and the flight ends when progress passes the inner path's end."""

    def __init__(self, inner: Path, run_out_m: float):
        tx, ty, tz = inner.tangent(inner.gamma_end)
        speed = math.sqrt(tx * tx + ty * ty + tz * tz)
        if not speed > 0.0:
            raise ValueError(f"the {inner.name} path has no direction at its end: it cannot run out")
        super().__init__(inner.gamma_start, inner.gamma_end + run_out_m / speed)
        self.inner = inner
        self.run_out_m = float(run_out_m)
        self.name = inner.name
        self.params = inner.params
        self.registered_as = inner.registered_as
        self._end = inner.gamma_end
        self._p_end = inner.point(inner.gamma_end)
        self._t_end = (tx, ty, tz)
        self._speed = speed

    def spec(self) -> PathSpec:
        inner = self.inner.spec()
        return PathSpec(inner.name, inner.params, inner.gamma_end, self.run_out_m)

    @property
    def lap_gamma(self) -> float:
        """One lap is the inner path; the run-out is only there to aim at."""
        return self._end - self.gamma_start

    @property
    def corner_gammas(self) -> tuple[float, ...]:
        return tuple(getattr(self.inner, "corner_gammas", ()))

    # --- the curve --------------------------------------------------------------------------------
    def point(self, gamma: float) -> Vec3:
        if gamma <= self._end:
            return self.inner.point(gamma)
        s = min(gamma, self.gamma_end) - self._end
        p, t = self._p_end, self._t_end
        return p[0] + t[0] * s, p[1] + t[1] * s, p[2] + t[2] * s

    def tangent(self, gamma: float) -> Vec3:
        return self.inner.tangent(gamma) if gamma <= self._end else self._t_end

    def curvature(self, gamma: float) -> Vec3:
        return self.inner.curvature(gamma) if gamma <= self._end else (0.0, 0.0, 0.0)

    def points(self, gammas: np.ndarray) -> np.ndarray:
        g = np.clip(np.asarray(gammas, dtype=float), self.gamma_start, self.gamma_end)
        out = np.empty((len(g), 3))
        inside = g <= self._end
        if inside.any():
            out[inside] = self.inner.points(g[inside])
        s = g[~inside] - self._end
        out[~inside] = np.asarray(self._p_end) + np.outer(s, self._t_end)
        return out

    # --- searches: the inner path's own (often closed-form), then the straight part ----------------
    def arc_length(self, gamma_from: float, gamma_to: float) -> float:
        def along(g):
            g = self.clamp(g)
            if g <= self._end:
                return self.inner.arc_length(self.gamma_start, g)
            return self.inner.arc_length(self.gamma_start, self._end) + (g - self._end) * self._speed

        return along(gamma_to) - along(gamma_from)

    def gamma_after_arc(self, gamma_from: float, length: float) -> float:
        g0 = self.clamp(gamma_from)
        if g0 < self._end:
            left = self.inner.arc_length(g0, self._end)
            if length <= left:
                return self.inner.gamma_after_arc(g0, length)
            return self.clamp(self._end + (length - left) / self._speed)
        return self.clamp(g0 + length / self._speed)

    def closest(self, p: Vec3, gamma_from: float | None = None, gamma_to: float | None = None) -> ClosestPoint:
        lo = self.gamma_start if gamma_from is None else self.clamp(gamma_from)
        hi = self.gamma_end if gamma_to is None else self.clamp(gamma_to)
        best = None
        if lo <= self._end:
            best = self.inner.closest(p, lo, min(hi, self._end))
        if hi > self._end:
            # projection on the straight run-out, clamped to [max(lo, end), hi]
            q, t = self._p_end, self._t_end
            s = ((p[0] - q[0]) * t[0] + (p[1] - q[1]) * t[1] + (p[2] - q[2]) * t[2]) / (self._speed ** 2)
            g = min(max(self._end + s, max(lo, self._end)), hi)
            point = self.point(g)
            c = ClosestPoint(g, math.dist(p, point), point)
            if best is None or c.distance < best.distance:
                best = c
        return best

    def progress(self, p: Vec3, gamma_prev: float) -> ClosestPoint:
        if gamma_prev >= self._end:
            return self.closest(p, gamma_prev)
        return super().progress(p, gamma_prev)

    def first_at_distance(self, p: Vec3, gamma_from: float, radius: float) -> float | None:
        if gamma_from < self._end:
            found = self.inner.first_at_distance(p, gamma_from, radius)
            if found is not None and found <= self._end:
                return found
            start = self._end
        else:
            start = gamma_from
        # |p_end + t s − p| = r on the straight part: the larger root of a quadratic in s
        q, t = self._p_end, self._t_end
        d = (q[0] - p[0], q[1] - p[1], q[2] - p[2])
        a = self._speed ** 2
        b = 2.0 * (d[0] * t[0] + d[1] * t[1] + d[2] * t[2])
        c = d[0] ** 2 + d[1] ** 2 + d[2] ** 2 - radius * radius
        s0 = start - self._end
        if a * s0 * s0 + b * s0 + c >= 0.0:
            return start  # already outside the sphere
        disc = b * b - 4.0 * a * c
        if disc < 0.0:
            return None
        s = (-b + math.sqrt(disc)) / (2.0 * a)
        g = self._end + max(s, s0)
        return g if g <= self.gamma_end else None
