"""What the simulator tells the autopilot each HIL step (reference/mavlink-px4-compat-facts.md §1),
as a sensor profile (sitl.sensor_profile) says.

* HIL_SENSOR every step: accelerometer (specific force, body FRD) and gyroscope; magnetometer and
  barometer each at its own rate, with its ``fields_updated`` bits set only when fresh (PX4 tests all
  bits of a group).
* HIL_GPS at the GPS's rate, from the local position through the home's projection.  With a delay,
  the fix sent at t is the vehicle's state at t − delay (a ring of past observations) and carries that
  time in ``time_usec``, as Gazebo's delayed GPS messages do.  PX4 keeps that field only as the fix's
  UTC time (``time_utc_usec``), stamps a fix on arrival (``hrt_absolute_time()``) and subtracts
  EKF2_GPS_DELAY; our autopilot does the same (autopilot.estimator); no fix is sent before
  t = delay.  GPS lost (a profile event, or the zenoh ``gps`` op: ``gps_available``) means no
  HIL_GPS at all — what PX4's simulator does after ``failure gps off`` (SimulatorMavlink drops
  HIL_GPS while ``_gps_blocked``).
* HIL_STATE_QUATERNION: ground truth, as PX4's simulator sends it.
* ODOMETRY (if the profile says so): ground truth at float precision (LOCAL_NED / BODY_FRD).  PX4
  takes ODOMETRY from a simulator as an external pose; the autopilot's ``truth`` estimator uses it as
  its state estimate.  It stays truth whatever the profile's noise: an EKF ignores it.

The noise (sitl.sensor_noise) comes from one generator per sensor stream, each derived from the
run's seed in a fixed order.  A profile without noise (``ideal``) draws nothing and sends exactly what
quadpath always has: the noisy arithmetic is skipped, not done with zeros (−0.0 + 0.0 is +0.0).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from quadpath_interfaces.codec import messages as F
from quadpath_interfaces.frames import euler_to_quaternion, rotation_matrix
from quadpath_interfaces.geodesy import Home, course_over_ground_cdeg
from quadpath_interfaces.mavlink import mavlink
from sitl.sensor_noise import AxisNoise, AxisNoiseModel, ScalarNoise, random_walk_for
from sitl.sensor_profile import (
    DEFAULT_PROFILE,
    SensorProfile,
    delay_steps,
    load_sensor_profile,
    steps_per_sample,
)

# HIL_SENSOR_UPDATED_FLAGS groups, as PX4 tests them (all bits of a group)
ACCEL_BITS = 0x7
GYRO_BITS = 0x38
MAG_BITS = 0x1C0
BARO_BITS = 0x200 | 0x800 | 0x1000  # abs pressure, pressure altitude, temperature

NAN_COVARIANCE = [float("nan")] + [0.0] * 20
#: the sensor streams, in the fixed order their generators are derived from the run's seed
STREAMS = ("accelerometer", "gyroscope", "magnetometer", "barometer", "gps_position", "gps_velocity")
STREAM_DOMAIN = 0x53454E53  # "SENS": keeps these generators apart from the wind's (seeded by the seed alone)
PA_PER_HPA = 100.0


def isa_pressure_hpa(altitude_m: float) -> float:
    """International Standard Atmosphere, troposphere."""
    return 1013.25 * (1.0 - 2.25577e-5 * altitude_m) ** 5.25588


def isa_altitude_m(pressure_hpa: float) -> float:
    """The inverse of isa_pressure_hpa: the pressure altitude a barometer reports."""
    return (1.0 - (pressure_hpa / 1013.25) ** (1.0 / 5.25588)) / 2.25577e-5


def isa_temperature_c(altitude_m: float) -> float:
    return 15.0 - 0.0065 * altitude_m


def stream_rng(seed: int, stream: str, vehicle_index: int = 0) -> np.random.Generator:
    """One sensor stream's generator; vehicle i > 0 of a world gets its own family (its own sensors),
    vehicle 0 the run's (what a vehicle alone always drew)."""
    key = (STREAM_DOMAIN, STREAMS.index(stream)) + ((vehicle_index,) if vehicle_index else ())
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=key))


class SensorSuite:
    def __init__(self, home: Home, profile: SensorProfile | None = None, seed: int = 0,
                 hil_rate_hz: float = 250.0, vehicle_index: int = 0):
        self.home = home
        self.vehicle_index = vehicle_index  # among several vehicles: whose noise (stream_rng)
        self.profile = profile if profile is not None else load_sensor_profile(DEFAULT_PROFILE)
        self.hil_rate_hz = hil_rate_hz
        p = self.profile
        self.mag_every = steps_per_sample(p.magnetometer.rate_hz, "magnetometer.rate_hz", hil_rate_hz)
        self.baro_every = steps_per_sample(p.barometer.rate_hz, "barometer.rate_hz", hil_rate_hz)
        self.gps_every = steps_per_sample(p.gps.rate_hz, "gps.rate_hz", hil_rate_hz)
        self.gps_delay_steps = delay_steps(p.gps.delay_s, hil_rate_hz)
        self.earth_field = p.magnetometer.earth_field_ned  # NED, gauss
        self.eph_cm, self.epv_cm = p.gps.accuracy_cm
        self.gps_gap_events = tuple(e for e in p.events if e.kind == "gps_loss")
        self.gps_available = True  # the zenoh ``gps`` op: False drops every HIL_GPS until set again
        self.restart(seed)

    def restart(self, seed: int) -> None:
        """Fresh noise for a run: turn-on biases drawn again, biases and the GPS delay line emptied."""
        self.seed = int(seed)
        p, hil_dt = self.profile, 1.0 / self.hil_rate_hz
        a, g, m, b, gps = p.accelerometer, p.gyroscope, p.magnetometer, p.barometer, p.gps
        self.accel_noise = self._axis(AxisNoiseModel.imu(a.noise_density, a.random_walk, a.bias_correlation_time_s,
                                                         a.turn_on_bias_sigma, hil_dt), hil_dt, "accelerometer")
        self.gyro_noise = self._axis(AxisNoiseModel.imu(g.noise_density, g.random_walk, g.bias_correlation_time_s,
                                                        g.turn_on_bias_sigma, hil_dt), hil_dt, "gyroscope")
        self.mag_noise = self._axis(AxisNoiseModel((m.noise_gauss,) * 3, (m.random_walk,) * 3,
                                                   (m.bias_correlation_time_s,) * 3, (m.turn_on_bias_sigma_gauss,) * 3),
                                    self.mag_every * hil_dt, "magnetometer")
        self.baro_noise = None
        if b.noise_pa or b.drift_pa_per_s or b.drift_sigma_pa:
            tau = b.drift_correlation_time_s
            drift_rw = random_walk_for(b.drift_sigma_pa, tau) if b.drift_sigma_pa else 0.0
            self.baro_noise = ScalarNoise(b.noise_pa, drift_rw, tau, b.drift_pa_per_s, self.baro_every * hil_dt,
                                          stream_rng(self.seed, "barometer", self.vehicle_index))
        gps_dt = self.gps_every * hil_dt
        self.gps_position_noise = self._axis(_gps_model(gps.position_noise_m, gps.position_bias_sigma_m,
                                                        gps.position_bias_correlation_time_s), gps_dt, "gps_position")
        self.gps_velocity_noise = self._axis(_gps_model(gps.velocity_noise_mps, gps.velocity_bias_sigma_mps,
                                                        gps.velocity_bias_correlation_time_s), gps_dt, "gps_velocity")
        # (t_us, position NED, velocity NED) of the last delay + 1 steps
        self._gps_history = deque(maxlen=self.gps_delay_steps + 1)

    def _axis(self, model: AxisNoiseModel, dt: float, stream: str) -> AxisNoise | None:
        return None if model.silent else AxisNoise(model, dt, stream_rng(self.seed, stream, self.vehicle_index))

    def gps_on(self, t: float) -> bool:
        return self.gps_available and not any(e.active(t) for e in self.gps_gap_events)

    def describe(self) -> dict:
        """The resolved profile and the seed, for the truth log header and the metrics."""
        return {**self.profile.describe(), "seed": self.seed}

    def header_entry(self) -> dict:
        """What the truth log header says of the sensors: nothing for ``ideal`` (a log without a
        ``sensors`` entry was flown on ideal sensors, as every log from before the profiles was, and
        the default run's log stays byte for byte what it was), else ``{"sensors": describe()}``."""
        return {} if self.profile == load_sensor_profile(DEFAULT_PROFILE) else {"sensors": self.describe()}

    def messages(self, step: int, obs, gt_every: int) -> list:
        """The HIL messages for this step (``obs``: sitl.simulation.Observation), HIL_SENSOR last (its
        arrival is the autopilot's tick).  HIL_STATE_QUATERNION every ``gt_every`` steps (0: never)."""
        t_us, pos_ned, vel_ned = obs.t_us, obs.position_ned, obs.velocity_ned
        vel_frd, rates_frd, acc_frd = obs.velocity_frd, obs.rates_frd, obs.specific_force_frd
        roll, pitch, yaw = obs.euler_ned
        qw, qx, qy, qz = euler_to_quaternion(roll, pitch, yaw)
        out = []
        if self.profile.odometry:
            out.append(F.MAVLink_odometry_message(
                t_us, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, *pos_ned, [qw, qx, qy, qz],
                *vel_frd, *rates_frd, NAN_COVARIANCE, NAN_COVARIANCE, 0, mavlink.MAV_ESTIMATOR_TYPE_MOCAP, 100))
        lat, lon, alt = self.home.to_global(*pos_ned)
        if gt_every and step % gt_every == 0:
            out.append(F.MAVLink_hil_state_quaternion_message(
                t_us, [qw, qx, qy, qz], *rates_frd, round(lat * 1e7), round(lon * 1e7),
                round(alt * 1000.0), *(round(v * 100.0) for v in vel_ned), 0, 0,
                *(round(a / 9.80665 * 1000.0) for a in acc_frd)))
        gps = self._gps_message(step, t_us, pos_ned, vel_ned, lat, lon, alt)
        if gps is not None:
            out.append(gps)
        if self.accel_noise is not None:
            acc_frd = self.accel_noise.apply(*acc_frd)
        if self.gyro_noise is not None:
            rates_frd = self.gyro_noise.apply(*rates_frd)
        fields = ACCEL_BITS | GYRO_BITS
        mag = (0.0, 0.0, 0.0)
        pressure = pressure_alt = temperature = 0.0
        if step % self.mag_every == 0:
            fields |= MAG_BITS
            rot = rotation_matrix(roll, pitch, yaw)  # body FRD -> NED; the field goes the other way
            n, e, d = self.earth_field
            mag = tuple(rot[0][i] * n + rot[1][i] * e + rot[2][i] * d for i in range(3))
            if self.mag_noise is not None:
                mag = self.mag_noise.apply(*mag)
        if step % self.baro_every == 0:
            fields |= BARO_BITS
            pressure = isa_pressure_hpa(alt)
            pressure_alt = alt
            temperature = isa_temperature_c(alt)
            if self.baro_noise is not None:
                pressure = self.baro_noise.apply(pressure * PA_PER_HPA) / PA_PER_HPA
                pressure_alt = isa_altitude_m(pressure)
        out.append(F.MAVLink_hil_sensor_message(
            t_us, *acc_frd, *rates_frd, *mag, pressure, 0.0, pressure_alt, temperature, fields, 0))
        return out

    def _gps_message(self, step, t_us, pos_ned, vel_ned, lat, lon, alt):
        """This step's HIL_GPS, or None (not a GPS step, GPS lost, or no fix old enough yet)."""
        delayed = self.gps_delay_steps > 0
        if delayed:
            self._gps_history.append((t_us, pos_ned, vel_ned))
        if step % self.gps_every:
            return None
        position_noise, velocity_noise = self.gps_position_noise, self.gps_velocity_noise
        # the error processes run on at every fix time, sent or not: a receiver's errors are the sky's
        dn = position_noise.apply(0.0, 0.0, 0.0) if position_noise is not None else None
        dv = velocity_noise.apply(0.0, 0.0, 0.0) if velocity_noise is not None else None
        if not self.gps_on(t_us * 1e-6):
            return None
        if delayed:
            if len(self._gps_history) <= self.gps_delay_steps:
                return None  # nothing from delay ago yet
            t_us, pos_ned, vel_ned = self._gps_history[0]
            lat, lon, alt = self.home.to_global(*pos_ned)
        if dn is not None:
            lat, lon, alt = self.home.to_global(pos_ned[0] + dn[0], pos_ned[1] + dn[1], pos_ned[2] + dn[2])
        if dv is not None:
            vel_ned = (vel_ned[0] + dv[0], vel_ned[1] + dv[1], vel_ned[2] + dv[2])
        g = self.profile.gps
        ground = math.hypot(vel_ned[0], vel_ned[1])
        return F.MAVLink_hil_gps_message(
            t_us, g.fix_type, round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0), self.eph_cm, self.epv_cm,
            round(ground * 100.0), *(round(v * 100.0) for v in vel_ned),
            course_over_ground_cdeg(vel_ned[0], vel_ned[1]), g.satellites_visible, 0, 0)


def _gps_model(white: tuple[float, float], bias_sigma: tuple[float, float], tau: float) -> AxisNoiseModel:
    """North and east share the horizontal numbers, down the vertical ones."""
    h, v = bias_sigma
    rw = tuple(random_walk_for(s, tau) if s else 0.0 for s in (h, h, v))
    return AxisNoiseModel((white[0], white[0], white[1]), rw, (tau,) * 3)
