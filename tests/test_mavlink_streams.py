"""Telemetry as MAVSDK and QGroundControl read it (compat facts §4, §12): PX4's default rates on each
link, measured in simulated time; SET_MESSAGE_INTERVAL / GET_MESSAGE_INTERVAL; the health bits;
TIMESYNC; and the GCS link's .tlog, which pymavlink's mavlogdump.py reads."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autopilot.links import DEFAULT_RATES
from autopilot.tlog import frames
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import mavlink as M
from tests.mavlink_gcs import Gcs, realtime_stack

ACCEPTED = M.MAV_RESULT_ACCEPTED
SET_INTERVAL, GET_INTERVAL = M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_GET_MESSAGE_INTERVAL
SENSORS = 0x2F  # gyro, accel, mag, baro, GPS: what MAVSDK's health needs present and healthy
PREARM = 0x10000000
WINDOW_S = 4.0


def rate(stamps_ms: list[int]) -> float:
    """Messages per simulated second from their own time stamps."""
    return (len(stamps_ms) - 1) / ((stamps_ms[-1] - stamps_ms[0]) * 1e-3)


def own_stamps(recorded: list) -> list[int]:
    return [msg.time_boot_ms for _, msg in recorded]


def count_per_s(recorded: list) -> float:
    return len(recorded) / WINDOW_S


def test_a_datagram_splits_into_its_frames():
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    v2 = [bytes(m.pack(mav)) for m in (M.MAVLink_heartbeat_message(2, 12, 29, 0, 3, 3),
                                        M.MAVLink_system_time_message(1, 2))]
    signed = bytearray(v2[1])
    signed[2] |= 0x01  # incompat flag "signed": 13 more bytes follow the CRC
    signed += bytes(13)
    v1 = bytes([0xFE, 9]) + bytes(4 + 9 + 2)  # MAVLink 1: 6-byte header, 9 payload bytes, CRC
    datagram = v2[0] + bytes(signed) + v1 + v2[1]
    assert list(frames(datagram)) == [v2[0], bytes(signed), v1, v2[1]]
    assert list(frames(b"\x00garbage")) == []


@pytest.mark.integration
def test_default_rates_and_health_on_each_link(run_dir):
    with realtime_stack(run_dir) as (stack, gcs):
        api = Gcs(stack.ports.api_remote)
        try:
            gcs.record({"ATTITUDE"}, sim_s=0.5)  # both stations read from here on
            api.drain()
            kinds = {"ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "SYS_STATUS",
                     "HEARTBEAT", "EXTENDED_SYS_STATE", "GPS_RAW_INT", "HOME_POSITION", "BATTERY_STATUS", "ODOMETRY"}
            api.recording = kinds
            on_gcs = gcs.record(kinds, sim_s=WINDOW_S)
            api.drain()
            on_api = {k: [m for _, m in api.log if m.get_type() == k] for k in kinds}
            api_span_s = (api.log[-1][0] - api.log[0][0]) * 1e-3  # simulated, from the API link's own stamps
        finally:
            api.close()
    normal = DEFAULT_RATES["normal"]
    for kind in ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT"):
        assert rate(own_stamps(on_gcs[kind])) == pytest.approx(normal[getattr(M, f"MAVLINK_MSG_ID_{kind}")], rel=0.03)
    for kind, hz in (("SYS_STATUS", 1.0), ("HEARTBEAT", 1.0), ("EXTENDED_SYS_STATE", 1.0), ("GPS_RAW_INT", 1.0),
                     ("HOME_POSITION", 0.5), ("BATTERY_STATUS", 0.5)):
        assert abs(count_per_s(on_gcs[kind]) - hz) <= 1.0 / WINDOW_S + 1e-9, kind
    assert "ODOMETRY" not in on_gcs
    # the onboard link: PX4's onboard defaults (ATTITUDE 100 Hz, ODOMETRY 30 Hz, SYS_STATUS 5 Hz)
    assert rate([m.time_boot_ms for m in on_api["ATTITUDE"]]) == pytest.approx(100.0, rel=0.03)
    odometry = [m.time_usec // 1000 for m in on_api["ODOMETRY"]]
    assert rate(odometry) == pytest.approx(30.0, rel=0.05)
    assert len(on_api["SYS_STATUS"]) / api_span_s == pytest.approx(5.0, abs=0.5)

    # health, as MAVSDK reads it: all sensors present, enabled and healthy; pre-arm checks pass
    status = on_gcs["SYS_STATUS"][-1][1]
    assert status.onboard_control_sensors_present & SENSORS == SENSORS
    assert status.onboard_control_sensors_enabled & SENSORS == SENSORS
    assert status.onboard_control_sensors_health & (SENSORS | PREARM) == SENSORS | PREARM
    assert 14.0 < status.voltage_battery / 1000 < 17.0 and 0 < status.battery_remaining <= 100
    assert on_gcs["GPS_RAW_INT"][-1][1].fix_type >= M.GPS_FIX_TYPE_3D_FIX
    assert on_gcs["EXTENDED_SYS_STATE"][-1][1].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    home, position = on_gcs["HOME_POSITION"][-1][1], on_gcs["GLOBAL_POSITION_INT"][-1][1]
    assert (home.latitude, home.longitude) == (position.lat, position.lon) == (
        round(Home().lat_deg * 1e7), round(Home().lon_deg * 1e7))
    assert position.relative_alt == 0 and position.alt == home.altitude
    q = on_gcs["ATTITUDE_QUATERNION"][-1][1]
    assert math.isclose(math.hypot(q.q1, q.q2, q.q3, q.q4), 1.0, rel_tol=1e-6)
    battery = on_gcs["BATTERY_STATUS"][-1][1]
    assert battery.voltages[0] > 3500 and battery.voltages[4] == 65535  # 4 cells, mV; unused cells UINT16_MAX


@pytest.mark.integration
def test_message_intervals_change_in_simulated_time(run_dir):
    with realtime_stack(run_dir) as (stack, gcs):
        attitude = M.MAVLINK_MSG_ID_ATTITUDE

        def interval(msg_id: int) -> int:
            assert gcs.result(GET_INTERVAL, msg_id) == ACCEPTED
            return gcs.wait_message("MESSAGE_INTERVAL", lambda m: m.message_id == msg_id).interval_us

        assert interval(attitude) == 20000  # 50 Hz on a GCS link
        assert gcs.result(SET_INTERVAL, attitude, 100000) == ACCEPTED  # 10 Hz
        gcs.record({"ATTITUDE"}, sim_s=0.2)
        assert rate(own_stamps(gcs.record({"ATTITUDE"}, sim_s=WINDOW_S)["ATTITUDE"])) == pytest.approx(10.0, rel=0.03)
        assert interval(attitude) == 100000

        assert gcs.result(SET_INTERVAL, attitude, -1) == ACCEPTED  # off
        gcs.record({"ATTITUDE"}, sim_s=0.2)
        assert gcs.record({"ATTITUDE"}, sim_s=2.0)["ATTITUDE"] == []
        assert interval(attitude) == -1

        assert gcs.result(SET_INTERVAL, attitude, 0) == ACCEPTED  # back to the default
        gcs.record({"ATTITUDE"}, sim_s=0.2)
        assert rate(own_stamps(gcs.record({"ATTITUDE"}, sim_s=2.0)["ATTITUDE"])) == pytest.approx(50.0, rel=0.03)

        # a message the GCS link does not stream by default, at the rate asked for
        odometry = M.MAVLINK_MSG_ID_ODOMETRY
        assert interval(odometry) == -1
        assert gcs.result(SET_INTERVAL, odometry, 50000) == ACCEPTED
        gcs.record({"ODOMETRY"}, sim_s=0.2)
        stamps = [m.time_usec // 1000 for _, m in gcs.record({"ODOMETRY"}, sim_s=WINDOW_S)["ODOMETRY"]]
        assert rate(stamps) == pytest.approx(20.0, rel=0.03)

        # as PX4: a message that is not there FAILS, HEARTBEAT's rate is not for changing, any negative stops
        assert gcs.result(SET_INTERVAL, 9999, 100000) == M.MAV_RESULT_FAILED
        assert interval(9999) == 0  # not available here
        assert gcs.result(SET_INTERVAL, M.MAVLINK_MSG_ID_HEARTBEAT, 100000) == M.MAV_RESULT_FAILED
        assert gcs.result(SET_INTERVAL, attitude, -7) == ACCEPTED
        assert interval(attitude) == -1


@pytest.mark.integration
def test_timesync_is_answered_with_the_vehicle_clock(run_dir):
    with realtime_stack(run_dir) as (stack, gcs):
        gcs.mav.timesync_send(0, 123456789)
        reply = gcs.wait_message("TIMESYNC", lambda m: m.ts1 == 123456789)
        assert reply is not None
        assert abs(reply.tc1 / 1e6 - gcs.sim_ms) < 200  # simulated ns, within a few ticks of the telemetry
        gcs.mav.timesync_send(5, 987654321)  # tc1 != 0: somebody's answer, not a request
        assert gcs.wait_message("TIMESYNC", lambda m: m.ts1 == 987654321, wall_s=1.0) is None


@pytest.mark.integration
def test_the_gcs_link_tlog_reads_with_mavlogdump(run_dir):
    tlog = run_dir / "gcs.tlog"
    with realtime_stack(run_dir, "--tlog", str(tlog)) as (stack, gcs):
        wall_start = time.time()
        assert gcs.result(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
        gcs.sleep_sim(2.0)
        stack.stop("autopilot")
    mavlogdump = Path(sys.executable).with_name("mavlogdump.py")
    out = subprocess.run([sys.executable, str(mavlogdump), str(tlog)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    kinds = {line.split(": ", 1)[1].split(" ", 1)[0] for line in lines if ": " in line}
    for kind in ("HEARTBEAT", "ATTITUDE", "SYS_STATUS", "AUTOPILOT_VERSION", "COMMAND_ACK"):  # sent
        assert kind in kinds, kind
    assert "COMMAND_LONG" in kinds  # received: both directions are logged
    assert sum(": ATTITUDE {" in line for line in lines) >= 0.9 * 50 * 2.0  # every one sent: 50 Hz, 2 s
    # the records: 8-byte big-endian µs timestamps, wall clock, never going back
    data, stamps, i = tlog.read_bytes(), [], 0
    while i < len(data):
        stamps.append(int.from_bytes(data[i:i + 8], "big"))
        frame = next(frames(data[i + 8:]))
        i += 8 + len(frame)
    assert i == len(data)
    assert stamps == sorted(stamps) and wall_start - 10 < stamps[0] / 1e6 < time.time()
