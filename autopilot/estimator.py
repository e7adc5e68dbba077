"""The state estimate, converted once into the paper's frames for the Table 3 cascade.

Two estimators make the same ``Estimate`` record (QP_EST at boot): ``GroundTruthEstimator`` (0, the
default) takes the simulator's ground truth (ODOMETRY at float precision) plus the accelerometer;
``EkfEstimator`` (1) runs the onboard EKF (autopilot.ekf) on HIL_SENSOR and HIL_GPS alone.  Both are
fed every HIL message by the flight controller and asked for the estimate once per tick."""

from __future__ import annotations

import math
from typing import NamedTuple

from autopilot.ekf import ATT, POS, VEL, Ekf, EkfSettings, rotation_of
from quadpath_interfaces.frames import flip, flip_euler, quaternion_to_euler
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.records import VehicleState


class Estimate(NamedTuple):
    state: VehicleState  # paper frames
    du: float  # dU/dt, body-x acceleration: Quad-Sim's velocity-loop D signal
    dv: float  # dV/dt
    climb_rate: float  # ż, world z up: the altitude loop's D signal
    quaternion: tuple[float, float, float, float]  # NED body->world, for telemetry
    velocity_ned: tuple[float, float, float]
    acceleration_frd: tuple[float, float, float]  # specific force as measured


class GroundTruthEstimator:
    """The simulator's ground truth: ODOMETRY for the state; the specific force (the velocity loops'
    D signal) from the accelerometer, or with ``accel_from_truth`` from HIL_STATE_QUATERNION, whose
    mG are the truth whatever the sensor profile (a noisy accelerometer's turn-on bias would
    otherwise hold the vehicle off its setpoint: the truth estimator on px4-sitl sensors never
    settled)."""

    def __init__(self, gravity: float = 9.81, accel_from_truth: bool = False):
        self.gravity = gravity
        self.accel_from_truth = accel_from_truth
        self._odometry = None
        self._accel = (0.0, 0.0, -gravity)
        self.estimate: Estimate | None = None

    @property
    def valid(self) -> bool:
        return self.estimate is not None

    def on_odometry(self, msg) -> None:
        self._odometry = msg

    def on_accel(self, xacc: float, yacc: float, zacc: float) -> None:
        self._accel = (xacc, yacc, zacc)

    def on_hil_sensor(self, msg) -> None:
        if not self.accel_from_truth:
            self.on_accel(msg.xacc, msg.yacc, msg.zacc)

    def on_ground_truth(self, msg) -> None:
        """HIL_STATE_QUATERNION: its specific force, mG body FRD."""
        if self.accel_from_truth:
            self.on_accel(msg.xacc * MG, msg.yacc * MG, msg.zacc * MG)

    def on_gps(self, msg) -> None:
        """Ground truth needs no GPS."""

    @property
    def status(self):
        return None  # no estimator status to tell (no ESTIMATOR_STATUS, no AHRS bit)

    def update(self, t: float) -> Estimate | None:
        o = self._odometry
        if o is None:
            return None
        self.estimate = make_estimate(t, (o.x, o.y, o.z), (o.vx, o.vy, o.vz), (o.rollspeed, o.pitchspeed, o.yawspeed),
                                      tuple(o.q), self._accel, self.gravity)
        return self.estimate


def make_estimate(t: float, position_ned, velocity_frd, rates_frd, quaternion, accel_frd, gravity: float) -> Estimate:
    """The Estimate of a state in MAVLink frames, with the velocity loops' D signals from the
    specific force ``accel_frd``."""
    qw, qx, qy, qz = quaternion
    state = VehicleState.from_ned(t, position_ned, velocity_frd, rates_frd, quaternion_to_euler(qw, qx, qy, qz))
    fx, fy, _ = flip(*accel_frd)  # specific force, paper body frame
    g = gravity
    u, v, w, p, q, r = state.u, state.v, state.w, state.p, state.q, state.r
    sf, cf = math.sin(state.phi), math.cos(state.phi)
    st, ct = math.sin(state.theta), math.cos(state.theta)
    # v̇ = f + g^B − ω × v (eq. 1), g^B = (g sθ, −g cθ sφ, −g cθ cφ)
    du = fx + g * st - (q * w - r * v)
    dv = fy - g * ct * sf - (r * u - p * w)
    climb = -st * u + ct * sf * v + ct * cf * w
    vel_world = state.world_velocity()
    return Estimate(state, du, dv, climb, (qw, qx, qy, qz), flip(*vel_world), accel_frd)


def estimate_row(e: Estimate) -> tuple[float, ...]:
    """One row of the estimate log (quadpath_interfaces.estimate_log): MAVLink frames."""
    s = e.state
    return (s.t, *flip(s.x, s.y, s.z), *e.velocity_ned, *flip_euler(s.phi, s.theta, s.psi))


# --- the EKF --------------------------------------------------------------------------------------
# HIL_SENSOR_UPDATED_FLAGS groups as PX4's simulator_mavlink tests them (every bit of a group)
MAG_BITS = 0x1C0
BARO_BITS = 0x200 | 0x800 | 0x1000  # abs pressure, pressure altitude, temperature
#: s without a 3D fix before the GPS counts as lost: ten fixes of a 10 Hz receiver
GPS_TIMEOUT_S = 1.0


class EstimatorStatus(NamedTuple):
    """What the EKF says about itself: ESTIMATOR_STATUS, SYS_STATUS's AHRS bit, the pre-arm check
    and the navigation failsafe read it."""

    time_us: int
    aligned: bool  # attitude initialised from the accelerometer and magnetometer
    gps_fused: bool  # a GPS fix has initialised the position
    converged: bool  # accuracies below QP_EKF_REQ_* for QP_EKF_REQ_T, GPS fused
    gps_fresh: bool  # a 3D fix within GPS_TIMEOUT_S
    position_valid: bool  # horizontal position aided within EKF2_NOAID_TOUT
    height_valid: bool  # height aided (GPS or baro) within EKF2_NOAID_TOUT
    gps_glitch: bool  # the last GPS position was rejected by its gate
    vel_ratio: float
    pos_horiz_ratio: float
    pos_vert_ratio: float
    mag_ratio: float
    pos_horiz_accuracy: float  # m, 1σ
    pos_vert_accuracy: float
    velocity_accuracy: float  # m/s, 1σ (the largest axis)
    attitude_accuracy: float  # rad, 1σ (the largest axis)
    rejected: dict


def ekf_settings(params) -> EkfSettings:
    """The filter's settings from the EKF2_* parameters (autopilot.params)."""
    p = params
    return EkfSettings(
        gyro_noise=p["EKF2_GYR_NOISE"], accel_noise=p["EKF2_ACC_NOISE"], gyro_bias_noise=p["EKF2_GYR_B_NOISE"],
        accel_bias_noise=p["EKF2_ACC_B_NOISE"], gyro_bias_init=p["EKF2_GBIAS_INIT"],
        accel_bias_init=p["EKF2_ABIAS_INIT"], gyro_bias_limit=p["EKF2_GYR_B_LIM"], accel_bias_limit=p["EKF2_ABL_LIM"],
        gps_pos_noise=p["EKF2_GPS_P_NOISE"], gps_vel_noise=p["EKF2_GPS_V_NOISE"], baro_noise=p["EKF2_BARO_NOISE"],
        mag_noise=p["EKF2_MAG_NOISE"], gps_delay_s=p["EKF2_GPS_DELAY"] * 1e-3, gps_pos_gate=p["EKF2_GPS_P_GATE"],
        gps_vel_gate=p["EKF2_GPS_V_GATE"], baro_gate=p["EKF2_BARO_GATE"], mag_gate=p["EKF2_MAG_GATE"],
        declination_rad=math.radians(p["EKF2_MAG_DECL"]), covariance_interval_s=p["EKF2_PREDICT_US"] * 1e-6,
        output_tau_vel_s=p["EKF2_TAU_VEL"], output_tau_pos_s=p["EKF2_TAU_POS"])


class EkfEstimator:
    """The EKF on the simulator's HIL_SENSOR (IMU every tick; baro and mag when their
    ``fields_updated`` bits say fresh) and HIL_GPS (a 3D fix through the home's projection)."""

    accel_from_truth = False  # its acceleration is the accelerometer's, always

    def __init__(self, params, home: Home, gravity: float = 9.81):
        self.params = params
        self.home = home
        self.gravity = gravity
        self.ekf = Ekf(ekf_settings(params), gravity)
        self._sensor = None
        self._gps = None
        self._last_fix_us: int | None = None
        self._good_since_us: int | None = None
        self.converged = False
        self.estimate: Estimate | None = None
        self.status: EstimatorStatus | None = None

    @property
    def valid(self) -> bool:
        return self.estimate is not None

    def on_odometry(self, msg) -> None:
        """Ground truth is not the EKF's to see."""

    def on_ground_truth(self, msg) -> None:
        """Nor HIL_STATE_QUATERNION."""

    def on_hil_sensor(self, msg) -> None:
        self._sensor = msg

    def on_gps(self, msg) -> None:
        if msg.fix_type >= 3:
            self._gps = msg

    def update(self, t: float) -> Estimate | None:
        m, self._sensor = self._sensor, None
        if m is None:
            return self.estimate
        ekf = self.ekf
        t_us = m.time_usec
        fields = m.fields_updated
        gyro, accel = (m.xgyro, m.ygyro, m.zgyro), (m.xacc, m.yacc, m.zacc)
        mag_fresh = fields & MAG_BITS == MAG_BITS
        mag = (m.xmag, m.ymag, m.zmag)
        if not ekf.aligned:
            if not mag_fresh:
                return None  # wait for a magnetometer sample to align with
            ekf.align(t_us, accel, mag)
        ekf.predict(t_us, gyro, accel)
        gps, self._gps = self._gps, None
        if gps is not None:
            # Stamped on arrival (this tick), as PX4's simulator interface stamps a HIL_GPS with
            # hrt_absolute_time() and keeps time_usec only as the fix's UTC time; the EKF then
            # subtracts EKF2_GPS_DELAY to find when it was measured.
            self._last_fix_us = t_us
            position = self.home.to_local(gps.lat * 1e-7, gps.lon * 1e-7, gps.alt * 1e-3)
            velocity = (gps.vn * 0.01, gps.ve * 0.01, gps.vd * 0.01)
            ekf.fuse_gps(t_us, position, velocity, gps.eph * 0.01, gps.epv * 0.01)  # eph, epv in cm (PX4)
        if fields & BARO_BITS == BARO_BITS:
            ekf.fuse_baro(t_us, m.pressure_alt)
        if mag_fresh:
            ekf.fuse_mag(t_us, mag)
        self.status = self._status(t_us)
        q, v, position = ekf.output()
        r = rotation_of(q)
        vn, ve, vd = v
        velocity_frd = (r[0] * vn + r[3] * ve + r[6] * vd, r[1] * vn + r[4] * ve + r[7] * vd,
                        r[2] * vn + r[5] * ve + r[8] * vd)
        bg, ba = ekf.bg, ekf.ba
        rates = (gyro[0] - bg[0], gyro[1] - bg[1], gyro[2] - bg[2])
        specific_force = (accel[0] - ba[0], accel[1] - ba[1], accel[2] - ba[2])
        self.estimate = make_estimate(t, tuple(position), velocity_frd, rates, tuple(q), specific_force, self.gravity)
        return self.estimate

    def _status(self, t_us: int) -> EstimatorStatus:
        ekf, p = self.ekf, self.params
        noaid_us = p["EKF2_NOAID_TOUT"]
        h_acc = max(ekf.sigma(POS, 2))
        v_acc = ekf.sigma(POS + 2, 1)[0]
        vel_acc = max(ekf.sigma(VEL))
        att_acc = max(ekf.sigma(ATT))
        recent = _within(t_us, noaid_us)
        position_valid = recent(ekf.last_horizontal_aiding_us)
        height_valid = recent(ekf.last_vertical_aiding_us)
        gps_fresh = _within(t_us, GPS_TIMEOUT_S * 1e6)(self._last_fix_us)
        good = (ekf.position_initialised and position_valid and h_acc < p["QP_EKF_REQ_EPH"]
                and vel_acc < p["QP_EKF_REQ_EVH"] and att_acc < math.radians(p["QP_EKF_REQ_ATT"]))
        if not good:
            self._good_since_us = None
            self.converged = False
        elif self._good_since_us is None:
            self._good_since_us = t_us
        if good and t_us - self._good_since_us >= p["QP_EKF_REQ_T"] * 1e6:
            self.converged = True
        tests = ekf.tests
        glitch = ekf.last_gps_rejected_us is not None and ekf.last_gps_rejected_us == self._last_fix_us
        return EstimatorStatus(t_us, ekf.aligned, ekf.position_initialised, self.converged, gps_fresh,
                               position_valid, height_valid, glitch, tests["gps_vel"].ratio,
                               tests["gps_pos_h"].ratio, max(tests["gps_pos_v"].ratio, tests["baro"].ratio),
                               tests["mag"].ratio, h_acc, v_acc, vel_acc, att_acc, dict(ekf.rejected))


def _within(now_us: int, window_us: float):
    return lambda then_us: then_us is not None and now_us - then_us <= window_us


TRUTH, EKF = 0, 1  # QP_EST values
MG = 9.80665e-3  # m/s² per mG (HIL_STATE_QUATERNION's accelerations; sitl.sensors sends them so)


def make_estimator(params, home: Home, gravity: float):
    """The estimator QP_EST names (read at boot)."""
    if int(params["QP_EST"]) == EKF:
        return EkfEstimator(params, home, gravity)
    return GroundTruthEstimator(gravity, accel_from_truth=int(params["QP_EST_ACC"]) == 1)
