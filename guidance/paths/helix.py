"""The survey's helix, eq. (44): p_d(γ) = [A cos γ, A sin γ, c γ + z0], A = 3 m, c = 1 m/rad, z0 = 3 m.

Parameters: ``radius_m`` (A), ``pitch_m`` (the climb per turn, 2π c), ``start_altitude_m`` (z0) and
``turns`` (the γ range, 2π per turn; a course extends it to the laps flown)."""

from __future__ import annotations

import math

import numpy as np

from guidance.parameters import Param
from guidance.paths.base import RUN_OUT_LAPS, ClosestPoint, Path, Vec3

TWO_PI = 2.0 * math.pi
SEPARATE_TURNS_M = 2.0  # a pitch at least this large: no turn comes near another
RUN_OUT_RAD = 1.0  # = 2π RUN_OUT_LAPS, written exactly so every course is the one flown since issue 2


class Helix(Path):
    name = "helix"
    periodic = True
    parameters = (
        Param("radius_m", 3.0, "A, radius about the world z axis", "m", above=0.0, maximum=1000.0),
        Param("pitch_m", TWO_PI, "climb per turn, 2π c (c = 1 m/rad in eq. 44); 0 is a flat circle", "m",
              minimum=-1000.0, maximum=1000.0),
        Param("start_altitude_m", 3.0, "z0, altitude at γ = 0", "m", minimum=0.0, maximum=1000.0),
        Param("turns", 2.0 + RUN_OUT_LAPS, "turns of the curve (a course extends it to the laps flown)",
              above=0.0, maximum=1e4),
    )

    def __init__(self, radius_m: float = 3.0, pitch_m: float = TWO_PI, start_altitude_m: float = 3.0,
                 turns: float = 2.0 + RUN_OUT_LAPS, *, gamma_end: float | None = None):
        """``gamma_end`` (internal) gives the γ range directly instead of ``turns``."""
        if gamma_end is None:
            gamma_end = 4.0 * math.pi + RUN_OUT_RAD if turns == 2.0 + RUN_OUT_LAPS else TWO_PI * turns
        super().__init__(0.0, gamma_end)
        self.radius = float(radius_m)
        self.climb = float(pitch_m) / TWO_PI  # c, m per radian
        self.z0 = float(start_altitude_m)
        self.params = {"radius_m": self.radius, "pitch_m": float(pitch_m), "start_altitude_m": self.z0,
                       "turns": float(turns)}
        self._speed = math.hypot(self.radius, self.climb)  # ‖p′_d‖, constant on a helix

    def point(self, gamma: float) -> Vec3:
        a = self.radius
        return a * math.cos(gamma), a * math.sin(gamma), self.climb * gamma + self.z0

    def tangent(self, gamma: float) -> Vec3:
        a = self.radius
        return -a * math.sin(gamma), a * math.cos(gamma), self.climb

    def curvature(self, gamma: float) -> Vec3:
        a = self.radius
        return -a * math.cos(gamma), -a * math.sin(gamma), 0.0

    def points(self, gammas: np.ndarray) -> np.ndarray:
        g = np.asarray(gammas, dtype=float)
        return np.stack((self.radius * np.cos(g), self.radius * np.sin(g), self.climb * g + self.z0), axis=-1)

    def heading(self, gamma: float) -> float:
        return math.atan2(math.cos(gamma), -math.sin(gamma))

    def arc_length(self, gamma_from: float, gamma_to: float) -> float:
        return self._speed * (gamma_to - gamma_from)

    def gamma_after_arc(self, gamma_from: float, length: float) -> float:
        return self.clamp(gamma_from + length / self._speed)

    @property
    def lap_gamma(self) -> float:
        """γ per lap: one full turn."""
        return 2.0 * math.pi

    # --- closed-form searches -------------------------------------------------------------------
    # With (ρ, φ) the polar coordinates of the vehicle about the axis, the squared distance is
    #   g(γ) = ρ² + A² − 2Aρ cos(γ − φ) + (cγ + z0 − z)²,
    # a periodic term plus a parabola: one local minimum per turn, near γ = φ + 2πk.
    def _dist2(self, gamma: float, rho: float, phi: float, dz0: float) -> float:
        a, c = self.radius, self.climb
        h = c * gamma + dz0
        return rho * rho + a * a - 2.0 * a * rho * math.cos(gamma - phi) + h * h

    def _turn_minimum(self, gamma: float, rho: float, phi: float, dz0: float) -> float:
        a, c = self.radius, self.climb
        for _ in range(30):  # Newton on g′ = 0 from the bottom of the turn's cosine well
            s_, c_ = math.sin(gamma - phi), math.cos(gamma - phi)
            d1 = a * rho * s_ + c * (c * gamma + dz0)
            d2 = a * rho * c_ + c * c
            if d2 <= 1e-12:
                break
            step = d1 / d2
            step = max(min(step, 1.0), -1.0)  # stay inside the well
            gamma -= step
            if abs(step) < 1e-13:
                break
        return gamma

    def closest(self, p: Vec3, gamma_from: float | None = None, gamma_to: float | None = None) -> ClosestPoint:
        lo = self.gamma_start if gamma_from is None else self.clamp(gamma_from)
        hi = self.gamma_end if gamma_to is None else self.clamp(gamma_to)
        x, y, z = p
        rho, phi = math.hypot(x, y), math.atan2(y, x)
        dz0 = self.z0 - z
        best_g, best_d2 = lo, self._dist2(lo, rho, phi, dz0)
        d2 = self._dist2(hi, rho, phi, dz0)
        if d2 < best_d2:
            best_g, best_d2 = hi, d2
        k = math.floor((lo - phi) / (2.0 * math.pi)) - 1
        while phi + 2.0 * math.pi * k <= hi + 2.0 * math.pi:
            g = self._turn_minimum(phi + 2.0 * math.pi * k, rho, phi, dz0)
            if lo <= g <= hi:
                d2 = self._dist2(g, rho, phi, dz0)
                if d2 < best_d2:
                    best_g, best_d2 = g, d2
            k += 1
        return ClosestPoint(best_g, math.sqrt(max(best_d2, 0.0)), self.point(best_g))

    def first_at_distance(self, p: Vec3, gamma_from: float, radius: float) -> float | None:
        x, y, z = p
        rho, phi = math.hypot(x, y), math.atan2(y, x)
        dz0 = self.z0 - z
        r2 = radius * radius
        if self._dist2(gamma_from, rho, phi, dz0) >= r2:
            return gamma_from
        step = min(0.25, max(radius / self._speed, 1e-3))  # never jump over a whole crossing
        lo = gamma_from
        while lo < self.gamma_end:
            hi = min(lo + step, self.gamma_end)
            if self._dist2(hi, rho, phi, dz0) >= r2:
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    if self._dist2(mid, rho, phi, dz0) >= r2:
                        hi = mid
                    else:
                        lo = mid
                    if hi - lo < 1e-13:
                        break
                return hi
            lo = hi
        return None

    def for_laps(self, laps: float) -> Helix:
        """``laps`` turns and one radian more (the course of every helix flight since issue 2)."""
        if not laps > 0.0:
            raise ValueError("laps must be positive")
        return self.with_gamma_end(TWO_PI * laps + RUN_OUT_RAD)

    def progress(self, p: Vec3, gamma_prev: float) -> ClosestPoint:
        """Forward-only over the whole rest of the helix (Algorithms 3–4 as printed) while its turns are
        far apart; a flat or nearly flat helix repeats itself, so it takes the windowed search."""
        if abs(self.climb) * TWO_PI >= SEPARATE_TURNS_M:
            return self.closest(p, gamma_prev)
        return super().progress(p, gamma_prev)
