"""A campaign file (``quadpath campaign FILE.toml``): a user's sweep, expanded to its runs, each
keyed by its whole configuration.

The file (README "Large campaigns")::

    [campaign]
    name = "gains"              # default: the file's name
    laps = 1.0                  # of each path's course (an open path: at most 1)
    duration_s = 30.0           # simulated s per run; default the course at 0.42 m/s + 3 s (the leaderboard's)
    rate_hz = 50.0              # the follower's rate; default its own

    [sweep]                     # every combination of these lists is a run
    followers = ["nlgl", "carrot"]            # required
    paths = ["helix", "circle"]               # default ["helix"]
    winds = ["none", "paper", "dryden:3"]     # `quadpath fly --wind` spellings; default ["none"]
    seeds = [1, 2]                            # default [0]
    airframes = ["table5"]                    # names or .toml files; default ["table5"]
    sensors = ["ideal"]                       # profiles or .toml files; default ["ideal"]
    start_offsets_m = [[0, 0, 0]]             # paper frame, from hover at the path start; default none

    [params.nlgl]               # a grid of follower parameters: every combination (a scalar: fixed)
    lookahead_m = [0.5, 0.59, 0.8]

    [path_params.circle]        # a grid of path parameters, the same way
    radius_m = [3.0, 5.0]

A run starts in hover at its course's start (plus the offset), facing along it.  Seeds only repeat
runs with something random in them (a wind other than ``none``, or sensors other than ``ideal``):
a deterministic run is flown once, with seed 0.  A follower that refuses a path (Feedback
Linearisation flies only a helix about the z axis) is not flown there: the refusal is its row.

A run's key is the SHA-256 of its whole configuration as flown (follower and every parameter value,
the course's description, start state, duration, wind and seed, the airframe's and sensor profile's
names *and file contents*), canonical JSON: the same run in any file, in any order, has the same key,
and a changed value, or an edited airframe file, makes a new one.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from guidance.followers.base import FollowerError
from guidance.parameters import ParameterError
from guidance.registry import build_path, follower_class
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, airframe_path, load_airframe
from quadpath_interfaces.frames import flip, flip_yaw
from sitl.sensor_profile import load_sensor_profile, profile_path
from sitl.wind import check_wind_spec
from tools.campaign import RunSpec

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

KEY_FORMAT = 1  # bump when what a key covers changes: older results are then flown again
KEY_CHARS = 16  # of the hex digest in names and tables (the whole digest is the row's key)
#: a run lasts its laps at this speed plus a margin, unless the file gives duration_s (the leaderboard's)
SLOWEST_LAP_SPEED_MPS = 0.42
RUN_MARGIN_S = 3.0
DETERMINISTIC = ("none", "ideal")  # the wind and the sensors with nothing random in them

SECTIONS = {
    "campaign": {"name", "laps", "duration_s", "rate_hz"},
    "sweep": {"followers", "paths", "winds", "seeds", "airframes", "sensors", "start_offsets_m"},
    "params": None,  # tables named after followers
    "path_params": None,  # tables named after paths
}


class SweepError(ValueError):
    """A campaign file that cannot be flown: one line saying where and why."""


@dataclass(frozen=True)
class SweepRun:
    """One run of a sweep: what it varies (the row's columns) and what is flown (``spec``)."""

    key: str
    name: str
    follower: str
    path: str
    wind: str
    seed: int
    airframe: str
    sensors: str
    params: dict
    path_params: dict
    start_offset_m: tuple[float, float, float]
    spec: RunSpec | None  # None: refused
    refusal: str | None = None
    laps: float = 1.0

    @property
    def condition(self) -> str:
        """What the vehicle flies in, for the report's columns: path and wind (and the rest when swept)."""
        return f"{self.path}, wind {self.wind}"

    def columns(self) -> dict:
        return {"key": self.key, "name": self.name, "follower": self.follower, "path": self.path,
                "wind": self.wind, "seed": self.seed, "airframe": self.airframe, "sensors": self.sensors,
                "params": self.params, "path_params": self.path_params,
                "start_offset_m": list(self.start_offset_m)}


@dataclass
class Sweep:
    name: str
    source: Path
    followers: list[str]
    paths: list[str]
    winds: list[str]
    seeds: list[int]
    airframes: list[str]
    sensors: list[str]
    start_offsets_m: list[tuple[float, float, float]]
    params: dict[str, dict[str, list]] = field(default_factory=dict)
    path_params: dict[str, dict[str, list]] = field(default_factory=dict)
    laps: float = 1.0
    duration_s: float | None = None
    rate_hz: float | None = None

    def runs(self) -> list[SweepRun]:
        """Every run of the grid, in the file's order (followers outermost), refusals included."""
        out = []
        # the registry's and the files' answers once each (an entry-point scan costs ~0.1 s)
        self._classes = {f: follower_class(f) for f in self.followers}
        self._airframes = {a: load_airframe(a) for a in self.airframes}
        self._identities = {**{a: identity(a, airframe_path) for a in self.airframes},
                            **{s: identity(s, sensor_profile_file) for s in self.sensors}}
        for follower in self.followers:
            for params in grid(self.params.get(follower, {})):
                for path in self.paths:
                    for path_params in grid(self.path_params.get(path, {})):
                        course = self._course(path, path_params)
                        for airframe, sensors, wind, offset in itertools.product(
                                self.airframes, self.sensors, self.winds, self.start_offsets_m):
                            seeded = (wind, sensors) != DETERMINISTIC
                            for seed in (self.seeds if seeded else [0]):
                                out.append(self._run(follower, params, path, path_params, course, airframe,
                                                     sensors, wind, offset, seed))
        return out

    def _course(self, path: str, params: dict):
        known = self.__dict__.setdefault("_courses", {})
        key = (path, json.dumps(params, sort_keys=True))
        if key not in known:
            known[key] = build_path(path, params).for_laps(self.laps)
        return known[key]

    def _run(self, follower, params, path, path_params, course, airframe, sensors, wind, offset, seed) -> SweepRun:
        refusal = None
        try:  # the follower's own refusal of this path (or of these parameters on it)
            self._classes[follower](course, dict(params), self._airframes[airframe])
        except (FollowerError, ParameterError, ValueError) as why:
            refusal = str(why)
        g0 = course.gamma_start
        px, py, pz = course.point(g0)
        position = flip(px + offset[0], py + offset[1], pz + offset[2])
        yaw = math.degrees(flip_yaw(course.heading(g0)))
        duration = self.duration_s or (course.arc_length(g0, g0 + self.laps * course.lap_gamma)
                                       / SLOWEST_LAP_SPEED_MPS + RUN_MARGIN_S)
        description = course.describe()
        wind_spec = {"model": wind, "seed": seed}
        config = {"format": KEY_FORMAT, "follower": follower, "params": dict(params), "path": description,
                  "position_ned": list(position), "yaw_deg": yaw, "duration_s": duration, "wind": wind_spec,
                  "rate_hz": self.rate_hz, "airframe": self._identities[airframe],
                  "sensors": self._identities[sensors]}
        key = run_key(config)
        tag = "-".join(slug(x) for x in (follower, path, wind) if x) + f"-s{seed}-{key[:KEY_CHARS]}"
        spec = None if refusal else RunSpec(name=tag, follower=follower, position_ned=position, yaw_deg=yaw,
                                            duration_s=duration, params=dict(params), wind=wind_spec,
                                            rate_hz=self.rate_hz, path=description)
        return SweepRun(key, tag, follower, path, wind, seed, airframe, sensors, dict(params), dict(path_params),
                        tuple(offset), spec, refusal, self.laps)


def run_key(config: dict) -> str:
    """SHA-256 of a run's configuration as canonical JSON (sorted keys, no spaces, repr floats)."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def identity(ref: str, resolve) -> dict:
    """A file reference by its name and its contents' digest (None where it resolves to no file)."""
    try:
        path = Path(resolve(ref))
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except (OSError, ValueError, TypeError):
        digest = None
    return {"name": Path(ref).stem if ref.endswith(".toml") else ref, "sha256": digest}


def sensor_profile_file(ref: str) -> Path:
    """The file a sensor profile reference names (a built-in profile's packaged file)."""
    return profile_path(ref)


def slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.]+", "-", str(text)).strip("-")


def grid(table: dict[str, list]) -> list[dict]:
    """Every combination of the table's values, keys in the file's order ({} for none)."""
    names = list(table)
    return [dict(zip(names, values)) for values in itertools.product(*(table[n] for n in names))]


# --- reading the file ---------------------------------------------------------------------------
def load_sweep(path: str | Path) -> Sweep:
    """The sweep of a campaign file, every name and parameter checked; SweepError says what is wrong."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise SweepError(f"{path}: cannot read it ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"{path}: not TOML: {exc}") from None
    return parse_sweep(data, path)


def parse_sweep(data: dict, source: Path) -> Sweep:
    where = str(source)

    def fail(message: str):
        raise SweepError(f"{where}: {message}")

    for section in data:
        if section not in SECTIONS:
            fail(f"unknown section [{section}] (known: {', '.join(f'[{s}]' for s in SECTIONS)})")
    for section, known in SECTIONS.items():
        table = data.get(section, {})
        if not isinstance(table, dict):
            fail(f"[{section}] must be a table")
        for key in table:
            if known is not None and key not in known:
                fail(f"unknown key {key!r} in [{section}] (known: {', '.join(sorted(known))})")
    campaign, sweep = data.get("campaign", {}), data.get("sweep", {})

    def names(key: str, default: list | None) -> list:
        value = sweep.get(key, default)
        if value is None:
            fail(f"[sweep] needs {key} = [...]")
        value = value if isinstance(value, list) else [value]
        if not value:
            fail(f"[sweep] {key} is empty")
        if len(set(map(json.dumps, value))) != len(value):
            fail(f"[sweep] {key} lists a value twice")
        return value

    followers = [str(f) for f in names("followers", None)]
    paths = [str(p) for p in names("paths", ["helix"])]
    winds = [str(w) for w in names("winds", ["none"])]
    seeds = names("seeds", [0])
    airframes = [str(a) for a in names("airframes", [DEFAULT_AIRFRAME])]
    sensors = [str(s) for s in names("sensors", ["ideal"])]
    offsets = names("start_offsets_m", [[0.0, 0.0, 0.0]])
    if not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds):
        fail(f"[sweep] seeds must be whole numbers >= 0, not {seeds}")
    if not all(isinstance(o, list) and len(o) == 3 and all(_number(v) for v in o) for o in offsets):
        fail("[sweep] start_offsets_m must be a list of [x, y, z] in metres")
    for f in followers:
        try:
            follower_class(f)
        except ValueError as exc:
            fail(f"follower {f!r}: {exc}")
    for w in winds:
        try:
            check_wind_spec(w)
        except ValueError as exc:
            fail(str(exc))
    for a in airframes:
        try:
            load_airframe(a)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            fail(f"airframe {a!r}: {exc}")
    for s in sensors:
        try:
            load_sensor_profile(s)
        except (OSError, ValueError) as exc:
            fail(f"sensors {s!r}: {exc}")
    laps = campaign.get("laps", 1.0)
    duration = campaign.get("duration_s")
    rate = campaign.get("rate_hz")
    for key, value in (("laps", laps), ("duration_s", duration), ("rate_hz", rate)):
        if value is not None and not (_number(value) and value > 0):
            fail(f"[campaign] {key} must be a positive number, not {value!r}")
    name = campaign.get("name", source.stem)
    if not isinstance(name, str) or not slug(name):
        fail(f"[campaign] name must be a non-empty string, not {name!r}")

    params = _grids(data.get("params", {}), followers, "params", "followers", fail)
    path_params = _grids(data.get("path_params", {}), paths, "path_params", "paths", fail)
    for f, table in params.items():
        cls = follower_class(f)
        for values in grid(table):
            try:
                cls.resolve_params(values)
            except (ParameterError, FollowerError) as exc:
                fail(f"[params.{f}]: {exc}")
    for p in paths:
        for values in grid(path_params.get(p, {})):
            try:
                build_path(p, values).for_laps(float(laps))
            except ValueError as exc:
                fail(f"path {p!r}{f' with {values}' if values else ''}: {exc}")
    return Sweep(name, source, followers, paths, winds, [int(s) for s in seeds], airframes, sensors,
                 [tuple(float(v) for v in o) for o in offsets], params, path_params, float(laps),
                 None if duration is None else float(duration), None if rate is None else float(rate))


def _grids(tables: Any, allowed: list[str], section: str, listed: str, fail) -> dict[str, dict[str, list]]:
    if not isinstance(tables, dict):
        fail(f"[{section}] must hold tables, e.g. [{section}.{allowed[0]}]")
    out = {}
    for owner, table in tables.items():
        if owner not in allowed:
            fail(f"[{section}.{owner}]: {owner!r} is not in [sweep] {listed} ({', '.join(allowed)})")
        if not isinstance(table, dict):
            fail(f"[{section}.{owner}] must be a table of name = value or [values]")
        grid_table = {}
        for k, v in table.items():
            values = v if isinstance(v, list) else [v]
            if not values:
                fail(f"[{section}.{owner}] {k} is empty")
            grid_table[k] = values
        out[owner] = grid_table
    return out


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
