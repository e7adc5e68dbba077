"""The stack's data as Foxglove messages: one conversion for both sinks (the MCAP file, the live view).

Frames: the scene frame ``world`` is the paper's z-up world frame (x north, y west, z up:
``quadpath_interfaces.frames.flip`` of NED), the frame Foxglove's 3D panel shows upright and the one
the paths are written in; ``base_link`` is the vehicle's body (x forward, y left, z up).  Every log
time is simulated time in ns; the plain ``/truth`` record keeps the log's own NED/FRD columns.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, load_airframe
from quadpath_interfaces.frames import euler_to_quaternion, flip, flip_euler, flip_yaw, wrap_pi
from quadpath_interfaces.truth import COLUMNS

WORLD = "world"
BODY = "base_link"

#: topic -> schema name: every channel either sink may open
TOPICS = {
    "/truth": "quadpath.Truth",
    "/vehicle/pose": "foxglove.PoseInFrame",
    "/tf": "foxglove.FrameTransform",
    "/scene/path": "foxglove.SceneUpdate",
    "/scene/vehicle": "foxglove.SceneUpdate",
    "/scene/trail": "foxglove.SceneUpdate",
    "/scene/target": "foxglove.SceneUpdate",
    "/scene/wind": "foxglove.SceneUpdate",
    "/wind/force": "foxglove.Vector3",
    "/path": "quadpath.Path",
    "/follower/status": "quadpath.FollowerStatus",
    "/autopilot/status": "quadpath.AutopilotStatus",
    "/plot/tracking": "quadpath.Tracking",
    "/plot/motors": "quadpath.Motors",
}
MAVLINK_RAW = "quadpath.MavlinkFrame"
MAVLINK_TYPED = "quadpath.MavlinkMessage"

#: how the scene looks (colours RGBA 0..1; sizes m): the survey's figures draw the path in black
PATH_COLOR = {"r": 0.1, "g": 0.1, "b": 0.1, "a": 1.0}
TRAIL_COLOR = {"r": 0.1, "g": 0.45, "b": 0.9, "a": 1.0}
TARGET_COLOR = {"r": 0.9, "g": 0.2, "b": 0.1, "a": 1.0}
WIND_COLOR = {"r": 0.2, "g": 0.7, "b": 0.3, "a": 1.0}
VEHICLE_COLOR = {"r": 0.95, "g": 0.6, "b": 0.1, "a": 1.0}
PATH_SPACING_M = 0.05  # between the drawn path's points: a chord's sagitta s²/8R is 0.1 mm on the 3 m helix
PATH_MAX_POINTS = 20_000
VEHICLE_HEIGHT_M = 0.1  # the drawn body's thickness (the airframe gives its span: twice the arm length)
TARGET_SIZE_M = 0.12
WIND_ARROW_M_PER_N = 1.0  # force arrow (paper wind: 0-1 N): 1 m per N; a velocity wind: 0.2 m per m/s
WIND_ARROW_M_PER_MPS = 0.2


@dataclass(frozen=True)
class Message:
    topic: str
    schema: str
    log_time_ns: int
    body: dict[str, Any]


def time_ns(t: float) -> int:
    return int(round(t * 1e9))


def stamp(t: float) -> dict[str, int]:
    ns = max(time_ns(t), 0)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _vec(p) -> dict[str, float]:
    return {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])}


def _pose(p=(0.0, 0.0, 0.0), q=(1.0, 0.0, 0.0, 0.0)) -> dict:
    return {"position": _vec(p), "orientation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}}


def entity(t: float, ident: str, frame: str = WORLD, **primitives) -> dict:
    """A foxglove.SceneEntity with the given primitive lists (the others empty)."""
    out = {"timestamp": stamp(t), "frame_id": frame, "id": ident, "lifetime": {"sec": 0, "nsec": 0},
           "frame_locked": frame != WORLD, "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"):
        out[kind] = primitives.get(kind, [])
    return out


def scene(*entities: dict) -> dict:
    return {"deletions": [], "entities": list(entities)}


def scene_pose(row) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    """(position, quaternion w x y z) of the vehicle in the scene frame, from a truth row (NED/FRD)."""
    position = flip(row[1], row[2], row[3])
    return position, euler_to_quaternion(*flip_euler(row[7], row[8], row[9]))


def path_scene(course, t: float) -> dict:
    """The course as one static line strip (published once)."""
    n = int(min(max(course.length / PATH_SPACING_M, 2), PATH_MAX_POINTS))
    points = course.points(np.linspace(course.gamma_start, course.gamma_end, n))
    line = {"type": 0, "pose": _pose(), "thickness": 0.03, "scale_invariant": False,
            "points": [_vec(p) for p in points], "color": PATH_COLOR, "colors": [], "indices": []}
    return scene(entity(t, "path", lines=[line]))


class FlightScene:
    """Turns one flight's data into Messages.  Stateful: the trail, the forward-only search for the
    closest point of the course (tools.metrics.Track's), and the cadence of the scene topics.

    ``/truth`` and ``/vehicle/pose`` carry every truth row given (``every_row``); the scene, tf and
    plot topics one row per ``scene_every_s`` (a 3D view or a plot needs no 250 Hz), the trail one point per
    ``trail_every_s``, re-sent every ``trail_send_s``, the last ``trail_points`` of them."""

    def __init__(self, course=None, columns=COLUMNS, scene_every_s: float = 0.02, trail_every_s: float = 0.1,
                 trail_send_s: float = 0.5, trail_points: int = 600, every_row: bool = True,
                 airframe: str = DEFAULT_AIRFRAME):
        self.course = course
        span = 2.0 * load_airframe(airframe).arm_length  # rotor to rotor
        self.vehicle_size = (span, span, VEHICLE_HEIGHT_M)
        self.every_row = every_row  # False: the live view's rows at the scene's cadence only (its CPU is the stack's)
        self.columns = tuple(columns)
        self._index = {name: i for i, name in enumerate(self.columns)}
        self._air = [self._index.get(c) for c in ("air_n", "air_e", "air_d")]
        self.scene_every_s = scene_every_s
        self.trail_every_s = trail_every_s
        self.trail_send_s = trail_send_s
        self.trail_points = trail_points
        self._next_scene = -math.inf
        self._next_trail = -math.inf
        self._next_trail_send = -math.inf
        self._trail: list[dict] = []
        self._gamma = None if course is None else course.gamma_start

    # --- the course ------------------------------------------------------------------------------
    def path_messages(self, t: float = 0.0) -> list[Message]:
        if self.course is None:
            return []
        ns = time_ns(t)
        return [Message("/scene/path", TOPICS["/scene/path"], ns, path_scene(self.course, t)),
                Message("/path", TOPICS["/path"], ns, {**self.course.spec().to_dict(), "length_m": self.course.length})]

    # --- ground truth ----------------------------------------------------------------------------
    def truth_messages(self, row) -> list[Message]:
        t = float(row[0])
        if not self.every_row and t < self._next_scene:
            return []
        row = [float(v) for v in row]
        ns = time_ns(t)
        position, q = scene_pose(row)
        pose = _pose(position, q)
        out = [Message("/truth", TOPICS["/truth"], ns, dict(zip(self.columns, row))),
               Message("/vehicle/pose", TOPICS["/vehicle/pose"], ns,
                       {"timestamp": stamp(t), "frame_id": WORLD, "pose": pose})]
        if t >= self._next_trail:
            self._next_trail = t + self.trail_every_s - 1e-9
            self._trail.append(_vec(position))
            del self._trail[:-self.trail_points]
        if t >= self._next_scene:
            self._next_scene = t + self.scene_every_s - 1e-9
            out += self._scene_messages(row, t, ns, pose)
        if t >= self._next_trail_send and len(self._trail) >= 2:
            self._next_trail_send = t + self.trail_send_s - 1e-9
            line = {"type": 0, "pose": _pose(), "thickness": 0.02, "scale_invariant": False,
                    "points": list(self._trail), "color": TRAIL_COLOR, "colors": [], "indices": []}
            out.append(Message("/scene/trail", TOPICS["/scene/trail"], ns, scene(entity(t, "trail", lines=[line]))))
        return out

    def _scene_messages(self, row, t: float, ns: int, pose: dict) -> list[Message]:
        out = [Message("/tf", TOPICS["/tf"], ns, {"timestamp": stamp(t), "parent_frame_id": WORLD,
                                                  "child_frame_id": BODY, "translation": pose["position"],
                                                  "rotation": pose["orientation"]}),
               Message("/scene/vehicle", TOPICS["/scene/vehicle"], ns, scene(entity(t, "vehicle", frame=BODY, cubes=[
                   {"pose": _pose(), "size": _vec(self.vehicle_size), "color": VEHICLE_COLOR}], arrows=[
                   {"pose": _pose(), "shaft_length": 0.3, "shaft_diameter": 0.03, "head_length": 0.1,
                    "head_diameter": 0.08, "color": VEHICLE_COLOR}])))]
        ix = self._index
        out.append(Message("/plot/motors", TOPICS["/plot/motors"], ns,
                           {name: row[ix[name]] for name in ("cmd1", "cmd2", "cmd3", "cmd4",
                                                             "rpm1", "rpm2", "rpm3", "rpm4")}))
        speed = math.sqrt(row[ix["vn"]] ** 2 + row[ix["ve"]] ** 2 + row[ix["vd"]] ** 2)
        tracking = {"speed_mps": speed}
        if self.course is not None:
            p = flip(row[1], row[2], row[3])
            closest = self.course.progress(p, self._gamma)
            self._gamma = closest.gamma
            tracking.update(distance_m=closest.distance, gamma=closest.gamma, yaw_error_deg=math.degrees(
                wrap_pi(flip_yaw(row[ix["yaw"]]) - self.course.heading(closest.gamma))))
        out.append(Message("/plot/tracking", TOPICS["/plot/tracking"], ns, tracking))
        force = (row[ix["wind_n"]], row[ix["wind_e"]], row[ix["wind_d"]])
        air = tuple(row[i] for i in self._air) if None not in self._air else None
        if air is not None and all(math.isfinite(a) for a in air) and any(air):
            wind, scale = flip(*air), WIND_ARROW_M_PER_MPS
        elif any(force):
            wind, scale = flip(*force), WIND_ARROW_M_PER_N
        else:
            return out
        out.append(Message("/wind/force", TOPICS["/wind/force"], ns, _vec(flip(*force))))
        out.append(Message("/scene/wind", TOPICS["/scene/wind"], ns, scene(entity(t, "wind", arrows=[
            _arrow(pose["position"], wind, scale)]))))
        return out

    # --- the statuses ----------------------------------------------------------------------------
    def guidance_status(self, status: dict) -> list[Message]:
        t = float(status.get("t") or 0.0)
        ns = time_ns(t)
        body = dict(status)
        gamma = status.get("gamma_vtp") if status.get("gamma_vtp") is not None else status.get("gamma")
        out = []
        if self.course is not None and isinstance(gamma, (int, float)) and math.isfinite(gamma):
            target = self.course.point(self.course.clamp(float(gamma)))
            body["target"] = _vec(target)
            out.append(Message("/scene/target", TOPICS["/scene/target"], ns, scene(entity(t, "target", spheres=[
                {"pose": _pose(target), "size": _vec((TARGET_SIZE_M,) * 3), "color": TARGET_COLOR}]))))
        return [Message("/follower/status", TOPICS["/follower/status"], ns, body), *out]

    def autopilot_status(self, status: dict) -> list[Message]:
        return [Message("/autopilot/status", TOPICS["/autopilot/status"], time_ns(float(status.get("t") or 0.0)),
                        dict(status))]


def _arrow(origin: dict, vector, scale: float) -> dict:
    """An arrow from ``origin`` along ``vector`` (scene frame), ``scale`` m per unit of it: a
    foxglove ArrowPrimitive points along its pose's +x, so the pose turns +x onto the vector."""
    x, y, z = vector
    norm = math.sqrt(x * x + y * y + z * z)
    ux, uy, uz = x / norm, y / norm, z / norm
    # the shortest rotation from (1, 0, 0) to u: axis (0, -uz, uy), half-angle form
    w = 1.0 + ux
    if w < 1e-9:
        q = (0.0, 0.0, 0.0, 1.0)  # u = -x: half a turn about z
    else:
        s = math.sqrt(2.0 * w)
        q = (s / 2.0, 0.0, -uz / s, uy / s)
    length = max(norm * scale, 0.05)
    return {"pose": {"position": dict(origin), "orientation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}},
            "shaft_length": 0.8 * length, "shaft_diameter": 0.03, "head_length": 0.2 * length, "head_diameter": 0.08,
            "color": WIND_COLOR}
