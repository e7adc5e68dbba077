"""HEARTBEAT exactly as PX4 sends it (compat facts §3) and the flight modes behind it: POSCTL,
OFFBOARD, AUTO.TAKEOFF / LOITER / LAND / RTL, set with MAV_CMD_DO_SET_MODE (main and sub mode in
param2 / param3) and with SET_MODE, each change told in a STATUSTEXT."""

from __future__ import annotations

import time

import pytest

from autopilot.commander import Commander
from autopilot.params import ParamStore, flight_params, load_gains
from autopilot.telemetry import base_mode, heartbeat
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from quadpath_interfaces.records import ThrustTorque
from tests.mavlink_gcs import realtime_stack

CUSTOM, MANUAL, STABILIZE, GUIDED, AUTO, ARMED = 1, 64, 16, 8, 4, 128
ACCEPTED, DENIED, UNSUPPORTED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED, M.MAV_RESULT_UNSUPPORTED


def test_custom_modes_pack_main_and_sub_mode_as_px4():
    assert FlightMode.POSCTL == 0x00030000 and FlightMode.OFFBOARD == 0x00060000
    assert FlightMode.TAKEOFF == 0x02040000 and FlightMode.LOITER == 0x03040000
    assert FlightMode.MISSION == 0x04040000 and FlightMode.RTL == 0x05040000 and FlightMode.LAND == 0x06040000


def test_base_mode_follows_px4s_control_flags():
    commander = Commander(ParamStore(load_gains() + flight_params(50.0, 1)), lambda *_: None)
    auto = CUSTOM | AUTO | GUIDED | STABILIZE
    expected = {FlightMode.POSCTL: CUSTOM | MANUAL | STABILIZE, FlightMode.OFFBOARD: CUSTOM | STABILIZE,
                FlightMode.LOITER: auto, FlightMode.RTL: auto, FlightMode.MISSION: auto}
    for mode, flags in expected.items():
        commander.mode = mode
        commander.armed = False
        assert base_mode(commander) == flags, mode.label
        commander.armed = True
        assert base_mode(commander) == flags | ARMED, mode.label
    commander.mode = FlightMode.OFFBOARD
    commander.offboard_setpoint(ThrustTorque(10.0, 0.0, 0.0, 0.0), 0.0)  # attitude control bypassed
    assert base_mode(commander) == CUSTOM | ARMED
    commander.failsafe = "offboard-loss"
    assert heartbeat(commander).system_status == M.MAV_STATE_CRITICAL


@pytest.mark.integration
def test_heartbeat_content_and_rate(run_dir):
    with realtime_stack(run_dir) as (stack, gcs):
        beats = gcs.record({"HEARTBEAT"}, sim_s=5.0)["HEARTBEAT"]
    assert 4 <= len(beats) <= 6  # 1 Hz of simulated time
    for _, hb in beats:
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 1)
        assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
        assert hb.base_mode == CUSTOM | AUTO | GUIDED | STABILIZE  # disarmed in Hold
        assert hb.custom_mode == FlightMode.LOITER
        assert hb.system_status == M.MAV_STATE_STANDBY
        assert hb.mavlink_version == 3
        assert hb.get_msgbuf()[0] == 0xFD  # MAVLink 2


def stream_position_setpoints(gcs, x: float, y: float, z: float, wall_s: float) -> None:
    """Proof of life for OFFBOARD: a position + yaw setpoint (type_mask 2552) at 25 Hz wall."""
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        gcs.mav.set_position_target_local_ned_send(gcs.sim_ms, 1, 1, M.MAV_FRAME_LOCAL_NED, 2552,
                                                   x, y, z, 0, 0, 0, 0, 0, 0, 0, 0)
        gcs.pump(0.04)


@pytest.mark.integration
def test_modes_by_do_set_mode_and_set_mode(run_dir):
    with realtime_stack(run_dir, "--param", "RTL_RETURN_ALT=3") as (stack, gcs):
        assert gcs.result(M.MAV_CMD_DO_SET_MODE, CUSTOM, 1, 0) == UNSUPPORTED  # MANUAL: not flown here
        assert gcs.result(M.MAV_CMD_DO_SET_MODE, 0, 3, 0) == DENIED  # without CUSTOM_MODE_ENABLED
        assert gcs.result(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert gcs.set_mode(FlightMode.TAKEOFF) == ACCEPTED  # AUTO.TAKEOFF: climbs to MIS_TAKEOFF_ALT
        assert gcs.wait_sim(lambda g: g.custom_mode == FlightMode.LOITER and abs(g.height - 2.5) < 0.3, 15.0)
        assert gcs.heartbeat_msg.base_mode == CUSTOM | AUTO | GUIDED | STABILIZE | ARMED
        assert gcs.heartbeat_msg.system_status == M.MAV_STATE_ACTIVE

        assert gcs.set_mode(FlightMode.POSCTL) == ACCEPTED
        assert gcs.wait_sim(lambda g: g.custom_mode == FlightMode.POSCTL, 2.0)
        assert gcs.heartbeat_msg.base_mode == CUSTOM | MANUAL | STABILIZE | ARMED
        height = gcs.height
        gcs.sleep_sim(2.0)
        assert abs(gcs.height - height) < 0.1  # POSCTL holds position (no sticks)

        gcs.acks.clear()
        gcs.mav.set_mode_send(1, CUSTOM | ARMED, FlightMode.LOITER)  # the SET_MODE message, ACKed as PX4 does
        assert gcs.wait_message("COMMAND_ACK", lambda m: m.command == M.MAV_CMD_DO_SET_MODE).result == ACCEPTED
        assert gcs.wait_sim(lambda g: g.custom_mode == FlightMode.LOITER, 2.0)

        assert gcs.set_mode(FlightMode.OFFBOARD) == DENIED  # no setpoint stream yet
        assert any("Offboard denied" in t for t in gcs.texts)
        stream_position_setpoints(gcs, 1.0, 0.0, -2.5, wall_s=0.5)
        assert gcs.set_mode(FlightMode.OFFBOARD) == ACCEPTED
        stream_position_setpoints(gcs, 1.0, 0.0, -2.5, wall_s=2.0)
        assert gcs.custom_mode == FlightMode.OFFBOARD
        assert gcs.heartbeat_msg.base_mode == CUSTOM | STABILIZE | ARMED
        assert gcs.position[0] > 0.3  # following the setpoint north
        assert gcs.wait_sim(lambda g: g.custom_mode == FlightMode.LOITER, 3.0)  # setpoints stopped
        assert gcs.heartbeat_msg.system_status == M.MAV_STATE_CRITICAL  # in a failsafe
        assert any("offboard lost" in t for t in gcs.texts)

        assert gcs.set_mode(FlightMode.RTL) == ACCEPTED
        assert gcs.wait_sim(lambda g: g.custom_mode == FlightMode.LAND, 20.0)  # back home, descending
        assert gcs.wait_sim(lambda g: not g.armed, 20.0)  # landed and auto-disarmed
        x, y, _ = gcs.position
        assert abs(x) < 0.2 and abs(y) < 0.2
        texts = " | ".join(gcs.texts)
        for said in ("Armed", "Mode AUTO.TAKEOFF", "Mode POSCTL", "Mode OFFBOARD", "Mode AUTO.RTL", "Mode AUTO.LAND",
                     "Landing detected", "Disarmed"):
            assert said in texts
