"""COMMAND_LONG and COMMAND_INT (compat facts §7): every command answered with the right MAV_RESULT,
NaN meaning "default", UNSUPPORTED for what quadpath does not do, and no answer at all for commands
addressed to another system or component (PX4 behaviour)."""

from __future__ import annotations

import math

import pytest

from autopilot.telemetry import CAPABILITIES
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from tests.mavlink_gcs import NAN, realtime_stack

ACCEPTED, DENIED, UNSUPPORTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED
ARM, TAKEOFF, LAND, RTL = (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
                           M.MAV_CMD_NAV_RETURN_TO_LAUNCH)
REPOSITION, REQUEST = M.MAV_CMD_DO_REPOSITION, M.MAV_CMD_REQUEST_MESSAGE
INT32_MAX = 2**31 - 1
CHANGE_MODE = M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
HOME = Home()
METRES_PER_DEG_LAT = 111194.93  # Home's spherical earth


def test_autopilot_version_advertises_only_what_is_implemented():
    cap = CAPABILITIES
    for bit in ("MAVLINK2", "MISSION_INT", "COMMAND_INT", "PARAM_ENCODE_BYTEWISE", "SET_POSITION_TARGET_LOCAL_NED"):
        assert cap & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    for bit in ("MISSION_FLOAT", "PARAM_FLOAT", "FTP", "SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_GLOBAL_INT",
                "TERRAIN", "FLIGHT_TERMINATION", "MISSION_FENCE", "MISSION_RALLY", "PARAM_ENCODE_C_CAST"):
        assert not cap & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit


@pytest.mark.integration
def test_commands_on_the_ground(run_dir):
    with realtime_stack(run_dir) as (stack, gcs):
        # messages on request: ACK first, then the message
        ack = gcs.command(REQUEST, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        assert ack.result == ACCEPTED and (ack.target_system, ack.target_component) == (255, 190)
        version = gcs.wait_message("AUTOPILOT_VERSION")
        assert version.capabilities == CAPABILITIES and version.flight_sw_version >> 24 == 0
        assert gcs.result(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1, target=(0, 0)) == ACCEPTED  # system 0 too
        assert gcs.wait_message("AUTOPILOT_VERSION") is not None
        for command, params in ((REQUEST, (M.MAVLINK_MSG_ID_HOME_POSITION,)), (M.MAV_CMD_GET_HOME_POSITION, ())):
            assert gcs.result(command, *params) == ACCEPTED
            home = gcs.wait_message("HOME_POSITION")
            assert (home.latitude, home.longitude, home.altitude) == (
                round(HOME.lat_deg * 1e7), round(HOME.lon_deg * 1e7), round(HOME.alt_m * 1000))
        for msg_id, kind in ((M.MAVLINK_MSG_ID_BATTERY_STATUS, "BATTERY_STATUS"),
                             (M.MAVLINK_MSG_ID_ODOMETRY, "ODOMETRY"), (M.MAVLINK_MSG_ID_SYSTEM_TIME, "SYSTEM_TIME")):
            assert gcs.result(REQUEST, msg_id) == ACCEPTED
            assert gcs.wait_message(kind) is not None, kind  # ODOMETRY is not streamed on the GCS link

        # refused, with the reason PX4 would give
        assert gcs.result(REQUEST, 300) == DENIED  # PROTOCOL_VERSION: not in pymavlink's dialect; PX4 denies
        assert gcs.result(M.MAV_CMD_REQUEST_PROTOCOL_VERSION) == UNSUPPORTED  # a command quadpath does not implement
        assert gcs.result(REQUEST, 9999) == DENIED
        assert gcs.result(REQUEST) == DENIED  # which message?
        assert gcs.result(M.MAV_CMD_DO_SET_SERVO, 1, 1500) == UNSUPPORTED
        assert gcs.result(M.MAV_CMD_DO_SET_SERVO, 1, 1500, frame=M.MAV_FRAME_GLOBAL) == UNSUPPORTED
        assert gcs.result(TAKEOFF) == DENIED  # disarmed
        assert gcs.result(LAND) == DENIED
        assert gcs.result(RTL) == DENIED
        assert gcs.result(REPOSITION, -1, CHANGE_MODE, NAN, NAN, HOME.lat_deg, HOME.lon_deg, HOME.alt_m + 3) == DENIED
        assert gcs.result(ARM, 2) == DENIED  # neither arm nor disarm
        assert gcs.result(ARM, math.inf) == DENIED
        assert gcs.result(ARM, 1, 0, 0, 0, INT32_MAX, INT32_MAX, 0) == DENIED  # COMMAND_INT's marker in a LONG
        assert not gcs.armed

        # addressed to someone else: no answer at all
        assert gcs.command(ARM, 1, target=(2, 1), wall_s=1.0) is None
        assert gcs.command(ARM, 1, target=(1, 50), wall_s=1.0) is None
        assert gcs.command(ARM, 1, target=(0, 0), wall_s=1.0) is None  # broadcast: not for arming
        assert not gcs.armed

        # arming: COMMAND_LONG and COMMAND_INT, NaN for what is not given; force past a refusal
        assert gcs.result(ARM, 1) == ACCEPTED
        assert gcs.wait_sim(lambda g: g.armed, 2.0) and "Armed" in gcs.texts
        assert gcs.result(ARM, 0) == ACCEPTED
        assert gcs.result(ARM, 1, frame=M.MAV_FRAME_GLOBAL) == ACCEPTED
        assert gcs.result(ARM, 0, frame=M.MAV_FRAME_GLOBAL) == ACCEPTED
        assert gcs.wait_sim(lambda g: not g.armed, 2.0)
        assert gcs.set_mode(FlightMode.LAND) == ACCEPTED
        assert gcs.result(ARM, 1) == DENIED and any("Arming denied" in t for t in gcs.texts)
        assert gcs.result(ARM, 1, 21196) == ACCEPTED  # force
        assert gcs.result(ARM, 0) == ACCEPTED
        assert stack.processes["autopilot"].running()


@pytest.mark.integration
def test_commands_in_flight(run_dir):
    with realtime_stack(run_dir, "--param", "RTL_RETURN_ALT=3") as (stack, gcs):
        gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 3.0, M.MAV_PARAM_TYPE_REAL32)
        assert gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 3.0
        gcs.take_off(height=3.0)  # NAV_TAKEOFF, all NaN: to MIS_TAKEOFF_ALT

        # DO_REPOSITION as COMMAND_INT, relative altitude: 4 m north, 3.5 m up
        lat = HOME.lat_deg + 4.0 / METRES_PER_DEG_LAT
        ack = gcs.command(REPOSITION, -1, CHANGE_MODE, 0, NAN, lat * 1e7, HOME.lon_deg * 1e7, 3.5,
                          frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
        assert ack.result == ACCEPTED
        assert gcs.wait_sim(lambda g: math.dist(g.position, (4.0, 0.0, -3.5)) < 0.25, 20.0), gcs.position
        # ... as COMMAND_LONG (AMSL altitude, PX4's reading), already in Hold: no CHANGE_MODE needed
        assert gcs.result(REPOSITION, -1, 0, 0, NAN, HOME.lat_deg, HOME.lon_deg, HOME.alt_m + 3.0) == ACCEPTED
        assert gcs.wait_sim(lambda g: math.dist(g.position, (0.0, 0.0, -3.0)) < 0.25, 20.0), gcs.position
        # ... in LOCAL_NED (x, y in m × 1e4, z down)
        assert gcs.result(REPOSITION, -1, CHANGE_MODE, 0, NAN, 0, 2 * 1e4, -2.5,
                          frame=M.MAV_FRAME_LOCAL_NED) == ACCEPTED
        assert gcs.wait_sim(lambda g: math.dist(g.position, (0.0, 2.0, -2.5)) < 0.25, 20.0), gcs.position
        # absurd targets are refused and change nothing
        assert gcs.result(REPOSITION, -1, CHANGE_MODE, 0, NAN, 95.0, 8.5, NAN) == DENIED
        assert gcs.result(REPOSITION, -1, CHANGE_MODE, 0, NAN, NAN, NAN, HOME.alt_m + 1e6) == DENIED
        assert gcs.result(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 1e9) == DENIED
        assert gcs.result(REPOSITION, -1, CHANGE_MODE, 0, NAN, 0, 0, 0, frame=M.MAV_FRAME_BODY_FRD) == UNSUPPORTED
        assert gcs.custom_mode == FlightMode.LOITER

        assert gcs.result(ARM, 0) == DENIED and any("in air" in t for t in gcs.texts)  # not without force
        assert gcs.result(LAND) == ACCEPTED
        assert gcs.wait_sim(lambda g: g.last["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_LANDING, 2.0)
        assert gcs.wait_sim(lambda g: not g.armed, 20.0)  # landed, then auto-disarmed
        assert gcs.last["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_ON_GROUND
        x, y, _ = gcs.position
        assert math.hypot(x, y - 2.0) < 0.2  # where it was told to land: here

        # NAV_TAKEOFF as COMMAND_INT with a relative altitude, then home by NAV_RETURN_TO_LAUNCH
        assert gcs.result(ARM, 1) == ACCEPTED
        assert gcs.result(TAKEOFF, 0, 0, 0, NAN, 0, 0, 3.5, frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT) == ACCEPTED
        assert gcs.wait_sim(lambda g: abs(g.height - 3.5) < 0.3 and g.custom_mode == FlightMode.LOITER, 15.0)
        assert gcs.result(RTL) == ACCEPTED
        assert gcs.wait_sim(lambda g: not g.armed, 60.0)
        x, y, _ = gcs.position
        assert math.hypot(x, y) < 0.2
