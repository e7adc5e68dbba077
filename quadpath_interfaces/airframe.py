"""One airframe file read into one typed record.

The simulator uses all of it; the autopilot uses the motor map, the geometry of its mixer and the
hover throttle; the control-oriented followers use mass and inertia.  Each program loads the file it
is given, so a model mismatch between plant and controller is one command-line option away.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

AIRFRAME_DIR = Path(__file__).with_name("airframes")  # one .toml file per vehicle
DEFAULT_AIRFRAME = "table5"


@dataclass(frozen=True)
class Airframe:
    name: str
    layout: str  # "+" or "x"
    mass: float  # kg
    gravity: float  # m/s²
    arm_length: float  # m, hub centre to motor
    inertia: tuple[float, float, float]  # Jxx, Jyy, Jzz, kg m²
    thrust_coefficient: float  # c_T, N/rpm²
    torque_coefficient: float  # c_Q, N m/rpm²
    rotor_inertia: float  # J_m, kg m²
    spin_ccw: tuple[bool, bool, bool, bool]  # seen from above (paper z up)
    rpm_per_percent: float
    rpm_offset: float
    cutoff_percent: float
    motor_time_constant: float  # s
    linear_drag: tuple[float, float, float]  # N per m/s, body axes
    gyroscopic_sign: str  # "physical" | "paper-eq6"
    # drag on the air-relative velocity, body axes, only with a velocity wind (sitl/aero.py)
    air_drag_linear: tuple[float, float, float] = (0.0, 0.0, 0.0)  # N per m/s
    air_drag_quadratic: tuple[float, float, float] = (0.0, 0.0, 0.0)  # N per (m/s)²

    # --- geometry -------------------------------------------------------------------------------
    @property
    def motor_positions(self) -> tuple[tuple[float, float], ...]:
        """(x, y) of motors 1..4 in the paper body frame (x forward, y left)."""
        d = self.arm_length
        if self.layout == "+":
            return ((d, 0.0), (0.0, d), (-d, 0.0), (0.0, -d))
        s = d * math.sin(math.pi / 4.0)
        return ((s, -s), (s, s), (-s, s), (-s, -s))

    @property
    def spin_signs(self) -> tuple[float, float, float, float]:
        """+1 for a rotor spinning counter-clockwise seen from above (angular momentum along +z)."""
        return tuple(1.0 if ccw else -1.0 for ccw in self.spin_ccw)

    @property
    def allocation(self) -> tuple[tuple[float, ...], ...]:
        """Eq. (7): rows T, τφ, τθ, τψ (paper body frame) times the motors' rpm².

        τφ = Σ y_i c_T ω_i², τθ = −Σ x_i c_T ω_i², τψ = −Σ s_i c_Q ω_i² (a CCW rotor's reaction is −z)."""
        ct, cq = self.thrust_coefficient, self.torque_coefficient
        pos, spin = self.motor_positions, self.spin_signs
        return (
            (ct, ct, ct, ct),
            tuple(y * ct for _, y in pos),
            tuple(-x * ct for x, _ in pos),
            tuple(-s * cq for s in spin),
        )

    # --- motor map ------------------------------------------------------------------------------
    def steady_rpm(self, percent: float) -> float:
        """Quad-Sim's throttle map: clip to [0, 100] %, cut off below 5 %, then linear."""
        percent = min(percent, 100.0)  # NaN stays NaN
        if percent < self.cutoff_percent:
            return 0.0
        return self.rpm_per_percent * percent + self.rpm_offset

    def percent_for_rpm(self, rpm: float) -> float:
        """Inverse of the throttle map on its running branch."""
        return (rpm - self.rpm_offset) / self.rpm_per_percent

    @property
    def max_rpm(self) -> float:
        return self.steady_rpm(100.0)

    @property
    def weight(self) -> float:
        return self.mass * self.gravity

    @property
    def hover_rpm(self) -> float:
        return math.sqrt(self.weight / (4.0 * self.thrust_coefficient))

    @property
    def hover_percent(self) -> float:
        """Quad-Sim's altitude feed-forward GOffset (38.87 % for Table 5)."""
        return self.percent_for_rpm(self.hover_rpm)

    # cached: the two normalise every thrust/torque setpoint, on both sides of the link, 250 times a
    # simulated second (an airframe is frozen, so they cannot go stale)
    @cached_property
    def max_thrust(self) -> float:
        return 4.0 * self.thrust_coefficient * self.max_rpm**2

    @cached_property
    def max_torques(self) -> tuple[float, float, float]:
        """Largest |τφ|, |τθ|, |τψ| the motors can make: the motors that push an axis at 100 %, the
        others stopped.  These normalise SET_ACTUATOR_CONTROL_TARGET controls[0..2] (DESIGN §6)."""
        w2 = self.max_rpm**2
        return tuple(sum(c for c in row if c > 0.0) * w2 for row in self.allocation[1:])


def airframe_path(name_or_path: str | Path) -> Path:
    candidate = Path(name_or_path)
    if candidate.suffix == ".toml" and candidate.exists():
        return candidate
    path = AIRFRAME_DIR / f"{name_or_path}.toml"
    if not path.exists():
        known = ", ".join(sorted(p.stem for p in AIRFRAME_DIR.glob("*.toml")))
        raise ValueError(f"unknown airframe {name_or_path!r} (known: {known}, or a .toml file)")
    return path


def load_airframe(name_or_path: str | Path = DEFAULT_AIRFRAME) -> Airframe:
    """Read an airframe file (a name from this folder or a path to a .toml file)."""
    with open(airframe_path(name_or_path), "rb") as fh:
        data = tomllib.load(fh)
    body, rotor, motor = data["body"], data["rotor"], data["motor"]
    layout = data.get("layout", "+").lower()
    if layout not in ("+", "x"):
        raise ValueError(f"airframe layout must be '+' or 'x', not {layout!r}")
    gyro = data.get("model", {}).get("gyroscopic_sign", "physical")
    if gyro not in ("physical", "paper-eq6"):
        raise ValueError(f"gyroscopic_sign must be 'physical' or 'paper-eq6', not {gyro!r}")
    return Airframe(
        name=data.get("name", Path(name_or_path).stem),
        layout=layout,
        mass=float(body["mass_kg"]),
        gravity=float(body.get("gravity_mps2", 9.81)),
        arm_length=float(body["arm_length_m"]),
        inertia=tuple(float(j) for j in body["inertia_kg_m2"]),
        thrust_coefficient=float(rotor["thrust_coefficient"]),
        torque_coefficient=float(rotor["torque_coefficient"]),
        rotor_inertia=float(rotor["inertia_kg_m2"]),
        spin_ccw=tuple(bool(s) for s in rotor["spin_ccw_from_above"]),
        rpm_per_percent=float(motor["rpm_per_percent"]),
        rpm_offset=float(motor["rpm_offset"]),
        cutoff_percent=float(motor["cutoff_percent"]),
        motor_time_constant=float(motor["time_constant_s"]),
        linear_drag=tuple(float(c) for c in data.get("drag", {}).get("linear_body_n_per_mps", (0, 0, 0))),
        gyroscopic_sign=gyro,
        air_drag_linear=three_numbers(data.get("aero", {}), "linear_n_per_mps"),
        air_drag_quadratic=three_numbers(data.get("aero", {}), "quadratic_n_per_mps2"),
    )


def three_numbers(table: dict, key: str) -> tuple[float, float, float]:
    """A per-axis coefficient triple (absent: zeros); ValueError unless three finite numbers ≥ 0."""
    values = tuple(float(v) for v in table.get(key, (0.0, 0.0, 0.0)))
    if len(values) != 3 or not all(math.isfinite(v) and v >= 0.0 for v in values):
        raise ValueError(f"airframe {key} must be three finite numbers >= 0")
    return values
