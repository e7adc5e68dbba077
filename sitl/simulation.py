"""The simulated world: one vehicle, its wind, simulated time and the ground-truth record.

Time advances only here, in HIL steps of ``hil_period_us`` (4 ms, PX4 SITL's 250 Hz), each made of
fixed physics steps of ``dt`` (1 ms, the paper's step).  Motor commands are held over a HIL step, as
a real ESC holds its last command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from quadpath_interfaces.airframe import Airframe
from quadpath_interfaces.frames import flip, flip_euler, flip_yaw
from sitl.aero import AirDrag
from sitl.dynamics import Quadrotor


@dataclass(frozen=True)
class InitialState:
    """Where a run starts, MAVLink frames: NED position (m), yaw (rad, NED), on the ground or airborne."""

    north: float = 0.0
    east: float = 0.0
    down: float = 0.0
    yaw: float = 0.0
    airborne: bool = False
    rpm: float | None = None  # all four motors; default: hover airborne, stopped on the ground

    @classmethod
    def from_dict(cls, d: dict) -> InitialState:
        pos = d.get("position_ned", (0.0, 0.0, 0.0))
        if len(pos) != 3 or not all(math.isfinite(float(v)) for v in pos):
            raise ValueError("position_ned must be three finite numbers")
        yaw = math.radians(float(d.get("yaw_deg", 0.0)))
        rpm = d.get("rpm")
        if rpm is not None and not (math.isfinite(float(rpm)) and 0.0 <= float(rpm) <= 20000.0):
            raise ValueError("rpm must be within 0..20000")
        return cls(float(pos[0]), float(pos[1]), float(pos[2]), yaw, bool(d.get("airborne", False)),
                   None if rpm is None else float(rpm))


class Observation(NamedTuple):
    """The vehicle at one HIL step in MAVLink frames (NED world, FRD body), computed once for the
    sensors and the truth log."""

    t_us: int
    position_ned: tuple[float, float, float]
    velocity_ned: tuple[float, float, float]
    velocity_frd: tuple[float, float, float]
    rates_frd: tuple[float, float, float]
    euler_ned: tuple[float, float, float]  # roll, pitch, yaw (rad)
    specific_force_frd: tuple[float, float, float]  # what the accelerometer reads, m/s²
    motor_rpm: tuple[float, ...]
    on_ground: bool

    @classmethod
    def of(cls, t_us: int, quad: Quadrotor) -> Observation:
        b = quad.body
        force, velocity = quad.outputs()
        return cls(t_us, flip(b.x, b.y, b.z), flip(*velocity), flip(b.u, b.v, b.w), flip(b.p, b.q, b.r),
                   flip_euler(b.phi, b.theta, b.psi), flip(*force), tuple(quad.motors.rpm), quad.on_ground)


class Simulation:
    def __init__(self, airframe: Airframe, wind, dt: float = 0.001, hil_period_us: int = 4000):
        self.airframe = airframe
        self.wind = wind
        self.quad = Quadrotor(airframe, dt)
        self.dt = dt
        self.hil_period_us = hil_period_us
        self.physics_per_hil = round(hil_period_us * 1e-6 / dt)
        if abs(self.physics_per_hil * dt - hil_period_us * 1e-6) > 1e-12:
            raise ValueError("the HIL period must be a whole number of physics steps")
        self.hil_step = 0
        self.armed = False
        #: wind time is measured from the last reset, in whole µs: a float difference of two absolute
        #: times would round either side of a gust's 10 s boundary depending on when the reset was
        self._wind_t0_us = 0
        self.air_drag = AirDrag(airframe)
        self._wind_step: int | None = None  # the HIL step _wind_now was computed for
        self._wind_now_value: tuple = ((0.0, 0.0, 0.0), None)

    @property
    def t_us(self) -> int:
        return self.hil_step * self.hil_period_us

    @property
    def t(self) -> float:
        return self.t_us * 1e-6

    def place(self, initial: InitialState) -> None:
        """Move the vehicle (time keeps running: the autopilot's clock must never go back)."""
        x, y, z = flip(initial.north, initial.east, initial.down)
        psi = flip_yaw(initial.yaw)
        if initial.airborne and z <= 0.0:
            raise ValueError("an airborne start needs an altitude above the ground (down < 0)")
        rpm = None if initial.rpm is None else [initial.rpm] * 4
        self.quad.place(x=x, y=y, z=z if initial.airborne else 0.0, psi=psi, rpm=rpm)
        # as a simulator just started: no wind force until the first step applies the wind (the last
        # run's force would otherwise reach the first sensor sample of this one)
        self.quad.wind_force = (0.0, 0.0, 0.0)
        self._wind_step = None

    def set_wind(self, wind) -> None:
        self.wind = wind
        self._wind_t0_us = self.t_us
        self._wind_step = None

    def wind_now(self) -> tuple[tuple[float, float, float], tuple[float, float, float] | None]:
        """(the wind's force on the vehicle, N NED; the air's velocity, m/s NED, or None for a force
        wind), held over the HIL step starting now; computed once per step (the truth row and the
        physics share it, and a turbulence model advances once)."""
        if self._wind_step != self.hil_step:
            t = (self.t_us - self._wind_t0_us) * 1e-6
            if self.wind.kind == "force":
                self._wind_now_value = (self.wind.force(t), None)
            else:
                force, air = self.air_drag.wind_force(self.quad.body, self.wind, t)
                self._wind_now_value = (flip(*force), air)
            self._wind_step = self.hil_step
        return self._wind_now_value

    def apply_actuators(self, controls, armed: bool) -> None:
        """HIL_ACTUATOR_CONTROLS: controls[0..3] are motors 1..4 in 0..1 (i.e. 0..100 %)."""
        self.armed = armed
        if not armed:
            self.quad.motors.command((0.0, 0.0, 0.0, 0.0))
        else:
            self.quad.motors.command([100.0 * c for c in controls[:4]])

    def advance(self) -> None:
        """One HIL step: the wind's force (world NED -> paper world) and the physics steps."""
        self.quad.wind_force = flip(*self.wind_now()[0])
        step = self.quad.step
        for _ in range(self.physics_per_hil):
            step()
        self.hil_step += 1

    def observe(self) -> Observation:
        return Observation.of(self.t_us, self.quad)

    def truth_row(self, obs: Observation | None = None) -> tuple[float, ...]:
        """One row of quadpath_interfaces.truth.COLUMNS for the current state (``obs``, this step's
        observation, if already made) and the commands and wind now held; with a velocity wind, the
        air's velocity follows (truth.AIR_VELOCITY_COLUMNS)."""
        o = obs if obs is not None else self.observe()
        (wn, we, wd), air = self.wind_now()
        row = (self.t, *o.position_ned, *o.velocity_ned, *o.euler_ned, *o.rates_frd, *o.velocity_frd,
               *o.motor_rpm, *self.quad.motors.command_percent, wn, we, wd,
               1.0 if self.armed else 0.0, 1.0 if o.on_ground else 0.0)
        return row if air is None else row + air
