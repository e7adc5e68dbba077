"""A smooth path through 3-D waypoints: a C² cubic spline, re-parametrised by arc length.

The spline p(u) interpolates the waypoints at u = their cumulative chord length (scipy's CubicSpline,
"not-a-knot" ends, or periodic when ``closed``).  The path is then p_d(γ) = p(u(γ)) with γ the arc
length, so ‖p′_d‖ = 1 and the followers' speeds and look-aheads mean metres along the curve:
s(u) is integrated per spline piece with 8-point Gauss–Legendre, and u(γ) inverted by Newton's method
on s(u) = γ from a table.  With v = dp/du, a = d²p/du²:  p′_d = v/‖v‖,  p″_d = (a − (v·a) v/‖v‖²)/‖v‖².

Unlike ``polyline`` (a mission's straight legs, with corners), this curve has continuous curvature, so
the control-oriented followers can fly it.  A loop in the spline, or a waypoint list that passes near
itself, is what ``Path.progress`` keeps the forward-only search from jumping across.

Waypoints: ``[[x, y, z], ...]`` in the paper's world frame (x north, y west, z up), or the name of a
file holding them — JSON ``{"waypoints": [[x, y, z], ...], "frame": "paper" | "ned"}`` or text, one
"x y z" per line (paper frame; '#' starts a comment).
"""

from __future__ import annotations

import json
import math
from bisect import bisect_right
from pathlib import Path as FilePath

import numpy as np

from guidance.parameters import Param
from guidance.paths.base import ArcLengthPath, Vec3
from quadpath_interfaces.frames import flip

#: a pleasant default route, about 22 m, climbing from 3 to 4.5 m
DEFAULT_WAYPOINTS = ([0.0, 0.0, 3.0], [4.0, 1.0, 3.3], [6.0, 5.0, 3.8], [3.0, 8.0, 4.3], [-1.0, 7.0, 4.5],
                     [-3.0, 3.0, 4.0])
_GAUSS_X, _GAUSS_W = np.polynomial.legendre.leggauss(8)
_GAUSS4 = tuple(zip(*(v.tolist() for v in np.polynomial.legendre.leggauss(4))))  # ample on 1/64 of a piece
_TABLE_PER_PIECE = 64


class Waypoints(ArcLengthPath):
    name = "waypoints"
    parameters = (
        Param("waypoints", [list(w) for w in DEFAULT_WAYPOINTS],
              "[[x, y, z], ...] (paper frame, z up) or a file name (module doc)", "m", kind="any"),
        Param("closed", False, "join the last waypoint back to the first (a periodic, C² loop)"),
    )

    def __init__(self, waypoints=DEFAULT_WAYPOINTS, closed: bool = False):
        pts = np.asarray(load_waypoints(waypoints), dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2 or not np.all(np.isfinite(pts)):
            raise ValueError("a waypoint path needs at least two finite [x, y, z] waypoints")
        keep = np.concatenate(([True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6))
        pts = pts[keep]
        if closed:
            if np.linalg.norm(pts[-1] - pts[0]) > 1e-6:
                pts = np.vstack((pts, pts[:1]))
            if len(pts) < 4:
                raise ValueError("a closed waypoint path needs at least three distinct waypoints")
        elif len(pts) < 2:
            raise ValueError("a waypoint path needs two distinct waypoints")
        self.periodic = bool(closed)
        knots = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))))
        bc = "periodic" if closed else ("not-a-knot" if len(pts) > 3 else "natural")
        from scipy.interpolate import CubicSpline  # here: a third of a second at every guidance start otherwise

        self._p = CubicSpline(knots, pts, bc_type=bc, axis=0)
        self._v = self._p.derivative(1)
        self._u_max = float(knots[-1])
        # arc length s(u) on a table: Gauss–Legendre on each sub-interval
        u = np.concatenate([np.linspace(k0, k1, _TABLE_PER_PIECE, endpoint=False) for k0, k1 in
                            zip(knots[:-1], knots[1:])] + [knots[-1:]])
        mid, half = 0.5 * (u[1:] + u[:-1]), 0.5 * (u[1:] - u[:-1])
        nodes = mid[:, None] + half[:, None] * _GAUSS_X[None, :]
        speed = np.linalg.norm(self._v(nodes.ravel()), axis=1).reshape(nodes.shape)
        s = np.concatenate(([0.0], np.cumsum((speed * _GAUSS_W[None, :]).sum(axis=1) * half)))
        self._u_table, self._s_table = u, s
        self._u_list, self._s_list = [float(x) for x in u], [float(x) for x in s]
        self._knots = [float(k) for k in knots]
        # per piece and axis: (c3, c2, c1, c0) of the cubic in (u − knot)
        self._coef = [tuple(tuple(float(self._p.c[k, i, axis]) for k in range(4)) for axis in range(3))
                      for i in range(len(knots) - 1)]
        self._last_gamma, self._last_u = math.nan, 0.0
        self._length = float(s[-1])
        super().__init__(0.0, self._length)
        self.waypoint_gammas = tuple(float(np.interp(k, u, s)) for k in knots)
        self.params = {"waypoints": pts[:-1].tolist() if closed else pts.tolist(), "closed": bool(closed)}

    @property
    def lap_gamma(self) -> float:
        return self._length

    # --- arc-length re-parametrisation --------------------------------------------------------------
    def _u_many(self, gammas: np.ndarray) -> np.ndarray:
        """u(γ) for many γ: the table's guess, then Newton steps on s(u) = γ (s′(u) = ‖v(u)‖)."""
        g = np.asarray(gammas, dtype=float)
        s = np.mod(g, self._length) if self.periodic else np.clip(g, 0.0, self._length)
        i = np.clip(np.searchsorted(self._s_table, s, side="right") - 1, 0, len(self._u_table) - 2)
        u0, s0 = self._u_table[i], self._s_table[i]
        u = np.interp(s, self._s_table, self._u_table)
        for _ in range(3):
            mid, half = 0.5 * (u0 + u), 0.5 * (u - u0)
            nodes = mid[:, None] + half[:, None] * _GAUSS_X[None, :]
            speed = np.linalg.norm(self._v(nodes.ravel()), axis=1).reshape(nodes.shape)
            arc = (speed * _GAUSS_W[None, :]).sum(axis=1) * half
            u = u - (s0 + arc - s) / np.maximum(np.linalg.norm(self._v(u), axis=1), 1e-12)
        return np.clip(u, 0.0, self._u_max)

    def _u(self, gamma: float) -> float:
        """u(γ) for one γ, in plain floats (the followers call this at 50–250 Hz): a table guess, then
        Newton steps with a 4-point Gauss–Legendre arc from the table node; the last answer is kept,
        as point, tangent and curvature usually ask for the same γ in turn."""
        if gamma == self._last_gamma:
            return self._last_u
        s = gamma % self._length if self.periodic else min(max(gamma, 0.0), self._length)
        i = min(max(bisect_right(self._s_list, s) - 1, 0), len(self._s_list) - 2)
        u0, s0 = self._u_list[i], self._s_list[i]
        u = u0 + (s - s0) * (self._u_list[i + 1] - u0) / max(self._s_list[i + 1] - s0, 1e-15)
        for _ in range(3):
            half, mid = 0.5 * (u - u0), 0.5 * (u + u0)
            arc = half * sum(w * self._speed(mid + half * x) for x, w in _GAUSS4)
            step = (s0 + arc - s) / max(self._speed(u), 1e-12)
            u -= step
            if abs(step) < 1e-12 * max(1.0, u):  # from the table's guess: two steps, typically
                break
        u = min(max(u, 0.0), self._u_max)
        self._last_gamma, self._last_u = gamma, u
        return u

    # --- the spline in plain floats ----------------------------------------------------------------
    def _piece(self, u: float) -> tuple[float, tuple]:
        i = min(max(bisect_right(self._knots, u) - 1, 0), len(self._coef) - 1)
        return u - self._knots[i], self._coef[i]

    def _eval(self, u: float, order: int) -> tuple[float, float, float]:
        """p, p′ or p″ of the spline at u (coefficients c3 dt³ + c2 dt² + c1 dt + c0 per axis)."""
        dt, c = self._piece(u)
        if order == 0:
            return tuple(((a * dt + b) * dt + e) * dt + f for a, b, e, f in c)
        if order == 1:
            return tuple((3.0 * a * dt + 2.0 * b) * dt + e for a, b, e, _ in c)
        return tuple(6.0 * a * dt + 2.0 * b for a, b, _, _ in c)

    def _speed(self, u: float) -> float:
        """‖dp/du‖, written out: the arc-length inversion calls it a dozen times per γ."""
        knots = self._knots
        i = min(max(bisect_right(knots, u) - 1, 0), len(self._coef) - 1)
        dt = u - knots[i]
        (ax, bx, cx, _), (ay, by, cy, _), (az, bz, cz, _) = self._coef[i]
        vx = (3.0 * ax * dt + 2.0 * bx) * dt + cx
        vy = (3.0 * ay * dt + 2.0 * by) * dt + cy
        vz = (3.0 * az * dt + 2.0 * bz) * dt + cz
        return math.sqrt(vx * vx + vy * vy + vz * vz)

    # --- the curve --------------------------------------------------------------------------------
    def point(self, gamma: float) -> Vec3:
        return self._eval(self._u(gamma), 0)

    def tangent(self, gamma: float) -> Vec3:
        x, y, z = self._eval(self._u(gamma), 1)
        n = math.sqrt(x * x + y * y + z * z)
        return x / n, y / n, z / n

    def curvature(self, gamma: float) -> Vec3:
        u = self._u(gamma)
        v, a = self._eval(u, 1), self._eval(u, 2)
        n2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        va = (v[0] * a[0] + v[1] * a[1] + v[2] * a[2]) / n2
        return tuple((ai - va * vi) / n2 for ai, vi in zip(a, v))

    def points(self, gammas: np.ndarray) -> np.ndarray:
        return self._p(self._u_many(gammas))



def load_waypoints(value) -> list[list[float]]:
    """A list of [x, y, z], or a file of them (module doc), as paper-frame points."""
    if not isinstance(value, (str, FilePath)):
        return [list(map(float, w)) for w in value]
    path = FilePath(value)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ValueError(f"cannot read the waypoint file {path}: {exc.strerror}") from None
    if text.lstrip().startswith("{"):
        try:
            doc = json.loads(text)
        except ValueError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc})") from None
        points = doc.get("waypoints") if isinstance(doc, dict) else None
        if not isinstance(points, list):
            raise ValueError(f'{path}: expected {{"waypoints": [[x, y, z], ...]}}')
        frame = doc.get("frame", "paper")
        if frame not in ("paper", "ned"):
            raise ValueError(f"{path}: frame must be paper or ned, not {frame!r}")
        points = [list(map(float, w)) for w in points]
        return [list(flip(*w)) for w in points] if frame == "ned" else points
    points = []
    for number, line in enumerate(text.splitlines(), 1):
        words = line.split("#", 1)[0].split()
        if not words:
            continue
        try:
            x, y, z = (float(w) for w in words)
        except ValueError:
            raise ValueError(f"{path}:{number}: expected 'x y z' in metres (paper frame, z up)") from None
        points.append([x, y, z])
    return points
