"""The EKF estimator as the autopilot runs it, on the simulator's own HIL messages (sitl.sensors for a
vehicle at rest): alignment, convergence and the pre-arm check, a GPS loss (dead reckoning, the
position invalid after EKF2_NOAID_TOUT, the baro keeping the height), the navigation failsafe's
events, ESTIMATOR_STATUS and SYS_STATUS's AHRS bit — and QP_EST 0 leaving all of it out."""

from __future__ import annotations

import math

import pytest

from autopilot.battery import Battery, BatteryReading
from autopilot.commander import CommanderView, LandedState
from autopilot.estimator import EkfEstimator, GroundTruthEstimator, make_estimator
from autopilot.failsafes import Action, Failsafes
from autopilot.mission import MissionView
from autopilot.params import ParamStore, flight_params, load_gains
from autopilot.snapshot import VehicleSnapshot
from autopilot.telemetry import estimator_status, sys_status
from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from sitl.dynamics import Quadrotor
from sitl.sensors import SensorSuite
from sitl.simulation import Observation

HOME = Home(47.0, 8.0, 500.0)
STEP_US = 4000


def params(**values) -> ParamStore:
    store = ParamStore(load_gains() + flight_params(50.0, 1))
    for name, value in values.items():
        assert store.set(name, value)[0], name
    return store


class RestingVehicle:
    """A vehicle on the ground at (north, east), yaw ``yaw``; its HIL messages step by step."""

    def __init__(self, north=3.0, east=-2.0, yaw=0.6):
        self.quad = Quadrotor(load_airframe())
        self.quad.place(x=north, y=-east, z=0.0, psi=-yaw)  # paper frame
        self.sensors = SensorSuite(HOME)
        self.step = 0

    def feed(self, estimator, seconds: float):
        """Feed ``seconds`` of messages as the flight controller does; the estimates made."""
        out = []
        for _ in range(round(seconds * 1e6 / STEP_US)):
            obs = Observation.of(self.step * STEP_US, self.quad)
            for msg in self.sensors.messages(self.step, obs, 0):
                kind = msg.get_type()
                if kind == "HIL_GPS":
                    estimator.on_gps(msg)
                elif kind == "ODOMETRY":
                    estimator.on_odometry(msg)
                elif kind == "HIL_SENSOR":
                    estimator.on_hil_sensor(msg)
            out.append(estimator.update(self.step * STEP_US * 1e-6))
            self.step += 1
        return out


def test_qp_est_chooses_the_estimator():
    assert isinstance(make_estimator(params(), HOME, 9.81), GroundTruthEstimator)
    assert isinstance(make_estimator(params(QP_EST=1), HOME, 9.81), EkfEstimator)
    assert GroundTruthEstimator().status is None  # nothing to tell: no ESTIMATOR_STATUS, no AHRS bit


def test_ground_truth_takes_the_specific_force_from_the_accelerometer_or_from_the_truth():
    """QP_EST_ACC 0: HIL_SENSOR's accelerometer; 1: HIL_STATE_QUATERNION's mG (1000 mG = 9.80665 m/s²)."""
    sensor = M.MAVLink_hil_sensor_message(0, 0.5, -0.25, -9.5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x3F)
    truth = M.MAVLink_hil_state_quaternion_message(0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 100, -50, -1000)
    odometry = M.MAVLink_odometry_message(0, M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_FRD, 0, 0, -1, [1, 0, 0, 0],
                                          0, 0, 0, 0, 0, 0, [math.nan] * 21, [math.nan] * 21, 0, 0, 100)
    for qp_est_acc, expected in ((0, (0.5, -0.25, -9.5)), (1, (0.980665, -0.4903325, -9.80665))):
        estimator = make_estimator(params(QP_EST_ACC=qp_est_acc), HOME, 9.81)
        for msg in (odometry, truth, sensor):
            {"ODOMETRY": estimator.on_odometry, "HIL_STATE_QUATERNION": estimator.on_ground_truth,
             "HIL_SENSOR": estimator.on_hil_sensor}[msg.get_type()](msg)
        assert estimator.update(0.0).acceleration_frd == pytest.approx(expected, rel=1e-12)


def test_the_ekf_aligns_at_rest_converges_and_then_allows_arming():
    store = params(QP_EST=1)
    ekf, vehicle = EkfEstimator(store, HOME, 9.81), RestingVehicle()
    failsafes = Failsafes(store, Battery())
    failsafes.navigation.source = lambda: ekf.status
    assert failsafes.arming_refusal(0.0, 0.0, 0.0, 0.0) is None  # no status yet: nothing said (est is None)
    first = vehicle.feed(ekf, 0.004)[0]
    assert first is not None  # HIL_SENSOR 0 carries the magnetometer: aligned at once
    assert first.state.psi == pytest.approx(-0.6, abs=1e-6)  # paper frame: ψ = −yaw
    assert failsafes.arming_refusal(0.004, 0.0, 0.0, 0.0) == "Preflight Fail: ekf2 not converged"
    vehicle.feed(ekf, 0.5)
    assert not ekf.status.converged  # QP_EKF_REQ_T (1 s) not yet held
    assert failsafes.arming_refusal(0.5, 0.0, 0.0, 0.0) == "Preflight Fail: ekf2 not converged"
    estimates = vehicle.feed(ekf, 3.5)  # yaw σ below QP_EKF_REQ_ATT (5°) after ~2.5 s at EKF2_MAG_NOISE 0.05 G
    assert ekf.status.converged and failsafes.arming_refusal(4.0, 0.0, 0.0, 0.0) is None
    s = estimates[-1].state
    assert (s.x, s.y, s.z) == pytest.approx((3.0, 2.0, 0.0), abs=0.02)  # paper frame: y = −east
    assert ekf.status.pos_horiz_accuracy < store["QP_EKF_REQ_EPH"]


def test_a_filter_without_gps_is_missing_data():
    store = params(QP_EST=1)
    ekf, vehicle = EkfEstimator(store, HOME, 9.81), RestingVehicle()
    vehicle.sensors.gps_available = False
    vehicle.feed(ekf, 0.1)
    failsafes = Failsafes(store, Battery())
    failsafes.navigation.source = lambda: ekf.status
    assert failsafes.arming_refusal(0.1, 0.0, 0.0, 0.0) == "Preflight Fail: ekf2 missing data"


def test_gps_loss_dead_reckons_invalidates_the_position_and_the_failsafe_lands():
    noaid_s = 2.0
    store = params(QP_EST=1, EKF2_NOAID_TOUT=noaid_s * 1e6, COM_POS_FS_DELAY=1.0)
    ekf, vehicle = EkfEstimator(store, HOME, 9.81), RestingVehicle()
    nav = Failsafes(store, Battery()).navigation
    nav.source = lambda: ekf.status
    events = []

    def run(seconds):
        for _ in range(round(seconds * 1e6 / STEP_US)):
            vehicle.feed(ekf, STEP_US * 1e-6)
            if (e := nav.update(vehicle.step * STEP_US * 1e-6)) is not None:
                events.append((round(vehicle.step * STEP_US * 1e-6, 3), e))

    run(2.0)
    aided = ekf.status
    assert aided.position_valid and aided.gps_fresh and not events
    vehicle.sensors.gps_available = False
    run(0.9)
    assert not events  # GPS_TIMEOUT_S (1 s) not yet over
    run(0.2)
    (t_lost, lost), = events
    assert lost.text.startswith("GPS lost") and lost.action == Action.WARN
    assert t_lost == pytest.approx(2.0 + 1.0, abs=0.11)  # the last fix at 1.996 s, 10 Hz
    run(noaid_s - 1.1 + 1.0 + 0.2)
    (t_fail, failure) = events[-1]
    assert failure.text == "Navigation failure: position lost, landing" and failure.action == Action.LAND
    assert t_fail == pytest.approx(2.0 + noaid_s + 1.0, abs=0.11)  # NOAID_TOUT, then COM_POS_FS_DELAY
    status = ekf.status
    assert not status.position_valid and status.height_valid  # the baro took over the height
    assert status.pos_horiz_accuracy > 2 * aided.pos_horiz_accuracy  # dead reckoning: less and less sure
    assert ekf.ekf.fused["baro"] > 0
    vehicle.sensors.gps_available = True
    run(0.2)
    assert events[-1][1].text == "GPS regained" and ekf.status.position_valid


def test_estimator_status_and_the_ahrs_bit_tell_what_the_filter_knows():
    store = params(QP_EST=1)
    ekf, vehicle = EkfEstimator(store, HOME, 9.81), RestingVehicle()
    estimate = vehicle.feed(ekf, 4.0)[-1]
    commander = CommanderView(FlightMode.LOITER, False, None, True, LandedState.ON_GROUND, False)
    battery = BatteryReading(4, 16.8, 0.0, 0.0, 100.0, M.MAV_BATTERY_CHARGE_STATE_OK)
    view = VehicleSnapshot(1_500_000, estimate, commander, (0.0,) * 4, None, None, battery, MissionView(0, 0, False),
                           HOME, 0.0, True, ekf.status)
    msg = estimator_status(view)
    want = (M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ | M.ESTIMATOR_VELOCITY_VERT | M.ESTIMATOR_POS_HORIZ_REL
            | M.ESTIMATOR_POS_HORIZ_ABS | M.ESTIMATOR_POS_VERT_ABS)
    assert msg.flags & want == want and not msg.flags & M.ESTIMATOR_GPS_GLITCH
    assert 0.0 < msg.pos_horiz_accuracy < 1.0 and 0.0 < msg.pos_vert_accuracy < 1.0
    assert 0.0 <= msg.vel_ratio < 1.0 and 0.0 <= msg.pos_horiz_ratio < 1.0 and 0.0 <= msg.mag_ratio < 1.0
    status = sys_status(view)
    assert status.onboard_control_sensors_present & M.MAV_SYS_STATUS_AHRS
    assert status.onboard_control_sensors_health & M.MAV_SYS_STATUS_AHRS
    assert status.onboard_control_sensors_health & 0x10000000  # converged: the pre-arm bit too
    truth = view._replace(estimator_status=None)
    assert estimator_status(truth) is None
    assert not sys_status(truth).onboard_control_sensors_present & M.MAV_SYS_STATUS_AHRS
    assert math.isfinite(msg.pos_vert_ratio)
