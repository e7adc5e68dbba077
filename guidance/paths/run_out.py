"""An open path with a straight run-out past its end: the course of a line, a spline or any open
user path (``Path.for_laps``).  Past γ_end of the inner path the curve goes on along its last tangent,
p_d(γ) = p_end + p′_end (γ − γ_end), so p′_d is continuous and p″_d = 0 there; a look-ahead near the
end has a point to aim at, and the flight ends when progress passes the inner path's end."""

from __future__ import annotations

import math

import numpy as np

from guidance.paths.base import ClosestPoint, Path, Vec3
from quadpath_interfaces.flight_record import PathSpec


class RunOut(Path):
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
