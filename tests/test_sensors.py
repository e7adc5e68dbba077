"""What the simulator sends the autopilot each HIL step (PX4's simulator protocol, compat facts §1)."""

import math

import pytest

from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.frames import quaternion_to_euler
from quadpath_interfaces.geodesy import Home
from sitl.dynamics import Quadrotor
from sitl.sensors import ACCEL_BITS, BARO_BITS, GYRO_BITS, MAG_BITS, SensorSuite, isa_pressure_hpa
from sitl.simulation import Observation

HOME = Home(47.0, 8.0, 500.0)


def messages(step, quad, gt_every=1):
    return {m.get_type(): m for m in SensorSuite(HOME).messages(step, Observation.of(step * 4000, quad), gt_every)}


def hovering_at(north, east, up, yaw=0.0):
    q = Quadrotor(load_airframe())
    q.place(x=north, y=-east, z=up, psi=-yaw)  # paper frame
    return q


def test_hil_sensor_is_sent_last_with_its_field_bits():
    quad = hovering_at(3.0, 4.0, 10.0)
    sent = SensorSuite(HOME).messages(0, Observation.of(0, quad), 1)
    assert sent[-1].get_type() == "HIL_SENSOR"  # its arrival is the autopilot's tick
    full = messages(0, quad)["HIL_SENSOR"].fields_updated
    assert full == ACCEL_BITS | GYRO_BITS | MAG_BITS | BARO_BITS  # 0x1FF | 0x1A00
    fast = messages(1, quad)["HIL_SENSOR"].fields_updated
    assert fast == ACCEL_BITS | GYRO_BITS  # mag and baro at 50 Hz only: every 5th step


def test_accelerometer_reads_specific_force_in_frd():
    sensor = messages(0, hovering_at(0.0, 0.0, 5.0))["HIL_SENSOR"]
    assert (sensor.xacc, sensor.yacc, sensor.zacc) == pytest.approx((0.0, 0.0, -9.81), abs=1e-6)  # hover: −g
    ground = Quadrotor(load_airframe())
    ground.place()
    sensor = messages(0, ground)["HIL_SENSOR"]
    assert sensor.zacc == pytest.approx(-9.81)  # the ground holds it up: the same reading at rest


def test_gps_and_ground_truth_agree_with_the_home_projection():
    quad = hovering_at(100.0, -50.0, 20.0, yaw=0.5)
    m = messages(0, quad)
    gps, truth, odo = m["HIL_GPS"], m["HIL_STATE_QUATERNION"], m["ODOMETRY"]
    lat, lon, alt = HOME.to_global(100.0, -50.0, -20.0)
    assert (gps.lat, gps.lon, gps.alt) == (round(lat * 1e7), round(lon * 1e7), round(alt * 1000))
    assert gps.fix_type == 3 and gps.satellites_visible >= 6
    assert (truth.lat, truth.lon, truth.alt) == (gps.lat, gps.lon, gps.alt)
    local = HOME.to_local(gps.lat * 1e-7, gps.lon * 1e-7, gps.alt * 1e-3)
    assert local == pytest.approx((100.0, -50.0, -20.0), abs=0.02)
    assert (odo.x, odo.y, odo.z) == pytest.approx((100.0, -50.0, -20.0))  # float precision, NED
    assert quaternion_to_euler(*odo.q)[2] == pytest.approx(0.5, abs=1e-6)
    assert messages(1, quad).get("HIL_GPS") is None  # 10 Hz, not every step


def test_barometer_and_magnetometer():
    quad = hovering_at(0.0, 0.0, 100.0, yaw=math.pi / 2)  # facing east
    sensor = messages(0, quad)["HIL_SENSOR"]
    assert sensor.abs_pressure == pytest.approx(isa_pressure_hpa(HOME.alt_m + 100.0), rel=1e-6)
    assert isa_pressure_hpa(0.0) == pytest.approx(1013.25)
    assert sensor.pressure_alt == pytest.approx(HOME.alt_m + 100.0)
    # the earth's field points north and down; facing east, north is on the vehicle's left (−y FRD)
    assert sensor.xmag == pytest.approx(0.0, abs=1e-9)
    assert sensor.ymag == pytest.approx(-0.21, abs=1e-9)
    assert sensor.zmag == pytest.approx(0.43, abs=1e-9)
