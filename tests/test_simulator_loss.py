"""Simulator loss, watched on the wall clock (autopilot.simulator_watch): in real time the sensors are
lost after QP_SIM_LOSS_T (health bits cleared, MAV_STATE_CRITICAL, "Simulator lost" once, arming
refused) and regained when the simulator steps again; in lockstep simulated time stands still, as in
PX4 SITL, and the autopilot says so and keeps answering on wall time.  The simulator is held and
released over zenoh (``quadpath/<vehicle>/sim/pause`` and ``…/resume``)."""

from __future__ import annotations

import contextlib

import pytest

from quadpath_interfaces.bus import open_session, query_json, sim_key
from quadpath_interfaces.mavlink import mavlink as M
from tests.mavlink_gcs import Gcs, gcs_statustexts, realtime_stack
from tools.launch import Stack

pytestmark = pytest.mark.integration

SENSORS = M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_GPS
LOSS_WALL_S = 5.0  # bound of each wall wait while simulated time stands still (the loss takes 0.5 s)


@contextlib.contextmanager
def sim_control(stack):
    session = open_session(connect=[stack.ports.zenoh_endpoint])
    try:
        yield lambda op: query_json(session, sim_key(stack.vehicle, op), timeout_s=10.0)
    finally:
        session.close()


def healthy(msg) -> bool:
    return msg.onboard_control_sensors_health & SENSORS == SENSORS


def arm(gcs: Gcs) -> int | None:
    return gcs.result(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)


def test_a_lost_real_time_simulator_clears_health_goes_critical_refuses_arming_and_recovers(run_dir):
    tlog = run_dir / "gcs.tlog"
    with realtime_stack(run_dir, "--tlog", str(tlog)) as (stack, gcs), sim_control(stack) as sim:
        assert gcs.wait_message("SYS_STATUS", healthy) is not None, "sensors never healthy"
        sim("pause")
        assert gcs.wait_message("STATUSTEXT", lambda m: m.text == "Simulator lost", wall_s=LOSS_WALL_S)
        assert gcs.wait_message("SYS_STATUS", lambda m: not healthy(m), wall_s=LOSS_WALL_S), "health bits kept"
        assert gcs.wait_message("HEARTBEAT", lambda m: m.get_srcComponent() == 1
                                and m.system_status == M.MAV_STATE_CRITICAL, wall_s=LOSS_WALL_S)
        assert arm(gcs) == M.MAV_RESULT_DENIED
        assert "Arming denied: sensors lost (simulator)" in gcs.texts
        gcs.pump(1.0)  # still lost a while later: told once
        assert gcs.texts.count("Simulator lost") == 1

        sim("resume")
        assert gcs.wait_message("STATUSTEXT", lambda m: m.text == "Simulator regained", wall_s=LOSS_WALL_S)
        assert gcs.wait_message("SYS_STATUS", healthy, wall_s=LOSS_WALL_S), "health bits not set again"
        assert gcs.wait_message("HEARTBEAT", lambda m: m.get_srcComponent() == 1
                                and m.system_status == M.MAV_STATE_STANDBY, wall_s=LOSS_WALL_S)
        assert arm(gcs) == M.MAV_RESULT_ACCEPTED
        assert gcs.result(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
    told = gcs_statustexts(tlog)  # the events are in the telemetry log, in order
    assert told.index("Simulator lost") < told.index("Simulator regained")


def test_in_lockstep_time_stands_still_and_the_autopilot_says_so_and_still_answers(run_dir):
    with Stack(run_dir) as stack:
        stack.start_sitl()  # lockstep: it steps as fast as the autopilot answers
        stack.start_autopilot()
        gcs = Gcs(stack.ports.gcs_remote)
        try:
            gcs.connect()  # the simulator is up: its zenoh endpoint listens
            with sim_control(stack) as sim:
                sim("pause")
                assert gcs.wait_message("STATUSTEXT", lambda m: m.text == "Waiting for the simulator (lockstep)",
                                        wall_s=LOSS_WALL_S)
                stood_at = sim("status")["t"]
                beats = [gcs.wait_message("HEARTBEAT", lambda m: m.get_srcComponent() == 1, wall_s=LOSS_WALL_S)
                         for _ in range(2)]
                assert all(beats) and all(b.system_status == M.MAV_STATE_STANDBY for b in beats)  # no failsafe
                assert arm(gcs) == M.MAV_RESULT_ACCEPTED  # commands answered on wall time
                assert gcs.result(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == M.MAV_RESULT_ACCEPTED
                assert sim("status")["t"] == stood_at
                assert "Simulator lost" not in gcs.texts
                sim("resume")
                assert gcs.wait_sim(lambda g: g.sim_ms > stood_at * 1000 + 500, 2.0), "time did not go on"
        finally:
            gcs.close()
