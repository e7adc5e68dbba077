"""Sensor profiles: what the simulated sensors measure, how noisily and how often (TOML data files).

A profile is a built-in name (``sitl/sensor_profiles/<name>.toml``: ``ideal``, ``px4-sitl``) or a
path to a ``.toml`` file with the same tables.  Every key is optional (the defaults are ``ideal``'s),
unknown keys are refused, and every number is checked: a bad file fails with one line naming it.

Rates are whole divisions of the 250 Hz HIL step (250, 125, 83.3, 62.5, 50 … Hz): each sensor
samples on its own HIL steps, and HIL_SENSOR's ``fields_updated`` names only the fresh ones.  The
GPS delay is a whole number of HIL steps.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from quadpath_interfaces.json_values import json_ready

PROFILE_DIR = Path(__file__).with_name("sensor_profiles")
DEFAULT_PROFILE = "ideal"
HIL_RATE_HZ = 250.0  # PX4 SITL's HIL_SENSOR rate (DESIGN §4)
EVENT_KINDS = ("gps_loss",)


class SensorProfileError(ValueError):
    pass


@dataclass(frozen=True)
class ImuSensor:
    """Accelerometer (m/s²) or gyroscope (rad/s), the Gazebo IMU plugin's four numbers."""

    noise_density: float = 0.0  # white, units·√s (units/s/√Hz for the gyro's rad/s)
    random_walk: float = 0.0  # bias diffusion, units/√s
    bias_correlation_time_s: float = math.inf  # ∞: the bias is a pure random walk
    turn_on_bias_sigma: float = 0.0  # units


@dataclass(frozen=True)
class Magnetometer:
    """Earth field at home and noise, gauss.  Either ``field_ned_gauss`` or declination,
    inclination and strength (the three numbers a WMM calculator gives)."""

    rate_hz: float = 50.0
    field_ned_gauss: tuple[float, float, float] | None = (0.21, 0.0, 0.43)
    declination_deg: float | None = None  # east of true north
    inclination_deg: float | None = None  # below the horizontal
    strength_gauss: float | None = None
    noise_gauss: float = 0.0  # white, σ per sample
    random_walk: float = 0.0  # bias diffusion, gauss/√s
    bias_correlation_time_s: float = math.inf
    turn_on_bias_sigma_gauss: float = 0.0

    @property
    def earth_field_ned(self) -> tuple[float, float, float]:
        if self.field_ned_gauss is not None:
            return self.field_ned_gauss
        d, i = math.radians(self.declination_deg), math.radians(self.inclination_deg)
        horizontal = self.strength_gauss * math.cos(i)
        return horizontal * math.cos(d), horizontal * math.sin(d), self.strength_gauss * math.sin(i)


@dataclass(frozen=True)
class Barometer:
    rate_hz: float = 50.0
    noise_pa: float = 0.0  # white, σ per sample
    drift_pa_per_s: float = 0.0  # a steady drift (PX4's SITL barometer)
    drift_sigma_pa: float = 0.0  # a Gauss-Markov drift: stationary σ …
    drift_correlation_time_s: float = math.inf  # … and correlation time (∞ with σ 0: none)


@dataclass(frozen=True)
class Gps:
    """Position noise per axis (horizontal north/east, vertical): white σ per fix plus a Gauss-Markov
    error (stationary σ, correlation time); velocity the same.  ``eph_cm``/``epv_cm``: what HIL_GPS
    reports; by default the 1-σ position error per horizontal axis / vertically, from the σ above."""

    rate_hz: float = 10.0
    delay_s: float = 0.0  # the fix sent at t is the vehicle's at t − delay
    fix_type: int = 3
    satellites_visible: int = 12
    position_noise_m: tuple[float, float] = (0.0, 0.0)  # (horizontal, vertical)
    position_bias_sigma_m: tuple[float, float] = (0.0, 0.0)
    position_bias_correlation_time_s: float = math.inf
    velocity_noise_mps: tuple[float, float] = (0.0, 0.0)
    velocity_bias_sigma_mps: tuple[float, float] = (0.0, 0.0)
    velocity_bias_correlation_time_s: float = math.inf
    eph_cm: int | None = None
    epv_cm: int | None = None

    @property
    def accuracy_cm(self) -> tuple[int, int]:
        """(eph, epv) in cm: the profile's, or √(white² + Gauss-Markov²) per axis, at least 1 cm."""
        def sigma_cm(i: int) -> int:
            return max(round(100.0 * math.hypot(self.position_noise_m[i], self.position_bias_sigma_m[i])), 1)
        return (self.eph_cm if self.eph_cm is not None else sigma_cm(0),
                self.epv_cm if self.epv_cm is not None else sigma_cm(1))


@dataclass(frozen=True)
class SensorEvent:
    kind: str  # "gps_loss": no HIL_GPS at all, as PX4's simulator does after "failure gps off"
    start_s: float
    duration_s: float

    def active(self, t: float) -> bool:
        """Whether the event holds at simulated time t; compared in whole µs, the HIL clock's unit,
        so an event starting on a step's time includes that step."""
        t_us = round(t * 1e6)
        return round(self.start_s * 1e6) <= t_us < round((self.start_s + self.duration_s) * 1e6)


@dataclass(frozen=True)
class SensorProfile:
    name: str = DEFAULT_PROFILE
    description: str = ""
    #: send ground-truth ODOMETRY every step: the ``truth`` estimator's input (an EKF ignores it)
    odometry: bool = True
    accelerometer: ImuSensor = field(default_factory=ImuSensor)
    gyroscope: ImuSensor = field(default_factory=ImuSensor)
    magnetometer: Magnetometer = field(default_factory=Magnetometer)
    barometer: Barometer = field(default_factory=Barometer)
    gps: Gps = field(default_factory=Gps)
    events: tuple[SensorEvent, ...] = ()

    def describe(self) -> dict:
        """The resolved profile, JSON-friendly (∞ as null), for the truth log header and the metrics."""
        out = json_ready(asdict(self))
        out["gps"]["eph_cm"], out["gps"]["epv_cm"] = self.gps.accuracy_cm
        out["magnetometer"]["field_ned_gauss"] = list(self.magnetometer.earth_field_ned)
        return out


# --- loading ------------------------------------------------------------------------------------
SECTIONS = {"accelerometer": ImuSensor, "gyroscope": ImuSensor, "magnetometer": Magnetometer,
            "barometer": Barometer, "gps": Gps}


def builtin_profiles() -> list[str]:
    return sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))


def profile_path(name_or_path: str | Path) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml":
        if not candidate.exists():
            raise SensorProfileError(f"sensor profile file {str(candidate)!r} does not exist")
        return candidate
    path = PROFILE_DIR / f"{name_or_path}.toml"
    if not path.exists():
        raise SensorProfileError(f"unknown sensor profile {str(name_or_path)!r} "
                                 f"(built-in: {', '.join(builtin_profiles())}, or a .toml file)")
    return path


def load_sensor_profile(name_or_path: str | Path = DEFAULT_PROFILE) -> SensorProfile:
    """Read and check a profile; any problem is one SensorProfileError line naming the file and key."""
    path = profile_path(name_or_path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise SensorProfileError(f"sensor profile {path}: {exc}") from None
    try:
        return profile_from_dict(data, default_name=path.stem)
    except SensorProfileError as exc:
        raise SensorProfileError(f"sensor profile {path}: {exc}") from None


def profile_from_dict(data: dict, default_name: str = "custom") -> SensorProfile:
    known = {"name", "description", "odometry", "events", *SECTIONS}
    _refuse_unknown(data, known, "")
    sections = {}
    for key, cls in SECTIONS.items():
        table = data.get(key, {})
        if not isinstance(table, dict):
            raise SensorProfileError(f"[{key}] must be a table")
        sections[key] = _section(cls, table, key)
    mag_table = data.get("magnetometer", {})
    if any(k in mag_table for k in ("declination_deg", "inclination_deg", "strength_gauss")):
        if "field_ned_gauss" in mag_table:
            raise SensorProfileError("magnetometer: field_ned_gauss or declination/inclination/strength, not both")
        sections["magnetometer"] = replace(sections["magnetometer"], field_ned_gauss=None)
    odometry = data.get("odometry", True)
    if not isinstance(odometry, bool):
        raise SensorProfileError("odometry must be true or false")
    events = data.get("events", [])
    if not isinstance(events, list):
        raise SensorProfileError("events must be an array of tables ([[events]])")
    profile = SensorProfile(name=str(data.get("name", default_name)), description=str(data.get("description", "")),
                            odometry=odometry, events=tuple(_event(e, i) for i, e in enumerate(events)), **sections)
    _check(profile)
    return profile


def _refuse_unknown(table: dict, known, where: str) -> None:
    for key in table:
        if key not in known:
            raise SensorProfileError(f"unknown key {where}{key!r} (known: {', '.join(sorted(known))})")


def _section(cls, table: dict, where: str):
    spec = {f.name: f for f in fields(cls)}
    _refuse_unknown(table, spec, f"{where}.")
    values = {}
    for key, raw in table.items():
        default = spec[key].default
        values[key] = _value(raw, default, f"{where}.{key}")
    return cls(**values)


def _value(raw, default, where: str):
    if isinstance(default, bool):
        if not isinstance(raw, bool):
            raise SensorProfileError(f"{where} must be true or false")
        return raw
    if isinstance(default, tuple) or (default is None and isinstance(raw, list)):
        if not isinstance(raw, list) or (isinstance(default, tuple) and len(raw) != len(default)):
            size = len(default) if isinstance(default, tuple) else 3
            raise SensorProfileError(f"{where} must be a list of {size} numbers")
        return tuple(_number(v, where) for v in raw)
    if isinstance(default, int) or (default is None and where.endswith("_cm")):
        if isinstance(raw, bool) or not isinstance(raw, int) or raw < 0:
            raise SensorProfileError(f"{where} must be a whole number ≥ 0")
        return raw
    if isinstance(raw, str) and raw.lower() in ("inf", "infinity"):
        return math.inf
    return _number(raw, where)


def _number(raw, where: str) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise SensorProfileError(f"{where} must be a number, not {raw!r}")
    value = float(raw)
    if math.isnan(value):
        raise SensorProfileError(f"{where} must be a number, not nan")
    return value


def _event(raw, index: int) -> SensorEvent:
    where = f"events[{index}]"
    if not isinstance(raw, dict):
        raise SensorProfileError(f"{where} must be a table")
    _refuse_unknown(raw, {"kind", "start_s", "duration_s"}, f"{where}.")
    kind = raw.get("kind")
    if kind not in EVENT_KINDS:
        raise SensorProfileError(f"{where}.kind must be one of {', '.join(EVENT_KINDS)}, not {kind!r}")
    start, duration = (_number(raw.get(k), f"{where}.{k}") for k in ("start_s", "duration_s"))
    if not (math.isfinite(start) and start >= 0.0 and duration > 0.0):
        raise SensorProfileError(f"{where}: start_s must be ≥ 0 and duration_s > 0 (simulated s)")
    return SensorEvent(kind, start, duration)


def steps_per_sample(rate_hz: float, where: str, hil_rate_hz: float = HIL_RATE_HZ) -> int:
    """HIL steps between samples of a sensor at ``rate_hz``: a whole number, or a clear refusal."""
    if not (math.isfinite(rate_hz) and 0.0 < rate_hz <= hil_rate_hz):
        raise SensorProfileError(f"{where} must be within (0, {hil_rate_hz:g}] Hz")
    steps = round(hil_rate_hz / rate_hz)
    if abs(hil_rate_hz / steps - rate_hz) > 1e-6 * rate_hz:
        ratio = hil_rate_hz / rate_hz
        near = sorted({hil_rate_hz / max(math.floor(ratio), 1), hil_rate_hz / math.ceil(ratio)})
        raise SensorProfileError(f"{where} = {rate_hz:g} Hz is not {hil_rate_hz:g} Hz / a whole number "
                                 f"(nearest: {' or '.join(f'{r:.6g}' for r in near)} Hz)")
    return steps


def delay_steps(delay_s: float, hil_rate_hz: float = HIL_RATE_HZ) -> int:
    steps = round(delay_s * hil_rate_hz)
    if not (math.isfinite(delay_s) and delay_s >= 0.0) or abs(steps / hil_rate_hz - delay_s) > 1e-9:
        raise SensorProfileError(f"gps.delay_s = {delay_s:g} s must be ≥ 0 and a whole number of "
                                 f"{1e3 / hil_rate_hz:g} ms HIL steps")
    return steps


def _check(p: SensorProfile) -> None:
    for key in ("accelerometer", "gyroscope"):
        s = getattr(p, key)
        _non_negative(key, noise_density=s.noise_density, random_walk=s.random_walk,
                      turn_on_bias_sigma=s.turn_on_bias_sigma)
        _positive(key, bias_correlation_time_s=s.bias_correlation_time_s)
    m = p.magnetometer
    steps_per_sample(m.rate_hz, "magnetometer.rate_hz")
    geo = (m.declination_deg, m.inclination_deg, m.strength_gauss)
    if any(v is not None for v in geo):
        if any(v is None for v in geo):
            raise SensorProfileError("magnetometer: declination_deg, inclination_deg and strength_gauss go together")
        if not (abs(m.inclination_deg) <= 90.0 and m.strength_gauss > 0.0 and math.isfinite(m.declination_deg)):
            raise SensorProfileError("magnetometer: inclination within ±90°, strength > 0, declination finite")
    elif not all(math.isfinite(v) for v in m.field_ned_gauss):
        raise SensorProfileError("magnetometer.field_ned_gauss must be finite")
    _non_negative("magnetometer", noise_gauss=m.noise_gauss, random_walk=m.random_walk,
                  turn_on_bias_sigma_gauss=m.turn_on_bias_sigma_gauss)
    _positive("magnetometer", bias_correlation_time_s=m.bias_correlation_time_s)
    b = p.barometer
    steps_per_sample(b.rate_hz, "barometer.rate_hz")
    _non_negative("barometer", noise_pa=b.noise_pa, drift_sigma_pa=b.drift_sigma_pa)
    _positive("barometer", drift_correlation_time_s=b.drift_correlation_time_s)
    if not math.isfinite(b.drift_pa_per_s):
        raise SensorProfileError("barometer.drift_pa_per_s must be finite")
    if b.drift_sigma_pa > 0.0 and math.isinf(b.drift_correlation_time_s):
        raise SensorProfileError("barometer.drift_sigma_pa needs a finite drift_correlation_time_s")
    g = p.gps
    steps_per_sample(g.rate_hz, "gps.rate_hz")
    delay_steps(g.delay_s)
    if g.fix_type > 8 or g.satellites_visible > 255:
        raise SensorProfileError("gps.fix_type must be 0..8 (GPS_FIX_TYPE) and satellites_visible 0..255")
    _non_negative("gps", position_noise_m=min(g.position_noise_m), position_bias_sigma_m=min(g.position_bias_sigma_m),
                  velocity_noise_mps=min(g.velocity_noise_mps), velocity_bias_sigma_mps=min(g.velocity_bias_sigma_mps))
    _positive("gps", position_bias_correlation_time_s=g.position_bias_correlation_time_s,
              velocity_bias_correlation_time_s=g.velocity_bias_correlation_time_s)
    for what, sigma, tau in (("position", g.position_bias_sigma_m, g.position_bias_correlation_time_s),
                             ("velocity", g.velocity_bias_sigma_mps, g.velocity_bias_correlation_time_s)):
        if max(sigma) > 0.0 and math.isinf(tau):
            raise SensorProfileError(f"gps.{what}_bias_sigma needs a finite {what}_bias_correlation_time_s")
    for key in ("eph_cm", "epv_cm"):
        if getattr(g, key) is not None and getattr(g, key) > 65535:
            raise SensorProfileError(f"gps.{key} must be 0..65535")


def _non_negative(where: str, **values: float) -> None:
    for key, v in values.items():
        if not (math.isfinite(v) and v >= 0.0):
            raise SensorProfileError(f"{where}.{key} must be a finite number ≥ 0, not {v:g}")


def _positive(where: str, **values: float) -> None:
    for key, v in values.items():
        if not v > 0.0:
            raise SensorProfileError(f"{where}.{key} must be > 0 (or \"inf\"), not {v:g}")
