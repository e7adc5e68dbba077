"""DESIGN §9 on the MAVLink links: malformed or truncated frames, bad CRCs, unknown ids, NaN/Inf and
absurd values, floods.  Each is dropped or refused, the control loop keeps running and the vehicle
keeps hovering; nothing leaves a traceback in the autopilot's log.  The seeded fuzz of every kind at
both links in OFFBOARD, and the lockstep flood, are in test_robustness.py."""

from __future__ import annotations

import math
import random
import time

import pytest

from quadpath_interfaces.bus import open_session, query_json, sim_key
from quadpath_interfaces.mavlink import mavlink as M
from tests.hostile_frames import garbage
from tests.mavlink_gcs import NAN, autopilot_log_clean, realtime_stack

pytestmark = pytest.mark.integration

INF = math.inf
REAL32 = M.MAV_PARAM_TYPE_REAL32
FLOOD_S = 1.0  # wall s of flood
FLOOD_SLICES = 4


def holding(gcs, hover) -> bool:
    """Still at the hold: horizontally within 0.2 m; vertically within the take-off transient of
    the Table 3 altitude loop (it overshoots MIS_TAKEOFF_ALT by ~0.55 m and settles in ~25 s)."""
    x, y, z = gcs.position
    return math.hypot(x - hover[0], y - hover[1]) < 0.2 and abs(-z - 2.5) < 0.7


def test_malformed_and_absurd_input_is_refused_while_hovering(run_dir):
    rng = random.Random(4)
    with realtime_stack(run_dir) as (stack, gcs):
        gcs.take_off()
        hover = gcs.position
        bind = ("127.0.0.1", stack.ports.gcs_bind)
        for datagram in garbage(gcs.mav, rng):
            gcs.conn.port.sendto(datagram, bind)
        # the last one ended in a cut-off frame: the next datagram is still read on its own, at once
        assert gcs.result(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE) == M.MAV_RESULT_ACCEPTED
        # NaN / Inf in setpoints (not in OFFBOARD: dropped, counted, told once)
        for x, vx in ((NAN, NAN), (INF, 0.0), (0.0, INF), (1e9, 0.0)):
            gcs.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111000000,
                                                       x, 0, -2.5, vx, 0, 0, 0, 0, 0, 0, 0)
        gcs.mav.set_actuator_control_target_send(0, 0, 1, 1, [INF, NAN, 0, 0.5, 0, 0, 0, 0])
        gcs.mav.set_position_target_local_ned_send(0, 1, 1, 77, 2552, 0, 0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0)
        # commands and parameters nobody could mean
        assert gcs.result(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, INF) == M.MAV_RESULT_DENIED
        assert gcs.result(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 1e3, 1e3, NAN) == M.MAV_RESULT_DENIED
        assert gcs.result(M.MAV_CMD_DO_SET_MODE, 1, 1e30, -5) == M.MAV_RESULT_UNSUPPORTED
        assert gcs.result(M.MAV_CMD_SET_MESSAGE_INTERVAL, NAN, 1000) == M.MAV_RESULT_DENIED
        assert gcs.result(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, NAN, 0, 0, 0, frame=200) == M.MAV_RESULT_UNSUPPORTED
        gcs.mav.param_set_send(1, 1, b"QP_ALT_KP", INF, REAL32)
        assert gcs.wait_message("PARAM_ERROR").error == M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
        gcs.conn.port.sendto(bytes(gcs.mav.param_set_encode(1, 1, b"X" * 16, 1.0, REAL32).pack(gcs.mav))
                             .replace(b"X" * 16, b"\xff\xfe" * 8), bind)  # not text at all
        gcs.mav.param_set_send(1, 1, b"QP_ALT_KP", 1.0, 77)  # a type that does not exist
        assert gcs.wait_message("PARAM_ERROR") is not None
        gcs.mav.mission_count_send(1, 1, 1, 0)
        assert gcs.wait_message("MISSION_REQUEST_INT") is not None
        gcs.mav.mission_item_int_send(1, 1, 0, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_NAV_WAYPOINT, 0, 1,
                                      INF, 0, 0, NAN, 0, 0, NAN, 0)
        assert gcs.wait_message("MISSION_ACK").type == M.MAV_MISSION_ERROR
        gcs.mav.set_mode_send(2, 1, 0x06040000)  # another system's: ignored

        gcs.sleep_sim(3.0)
        assert holding(gcs, hover), f"the vehicle left its hold: {gcs.position}"
        assert gcs.armed and gcs.custom_mode == 0x03040000
        assert gcs.result(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE) == M.MAV_RESULT_ACCEPTED
        assert any("Setpoint refused" in t for t in gcs.texts)
        assert stack.processes["autopilot"].running()
    assert autopilot_log_clean(stack)


def test_a_flood_neither_crashes_nor_stalls_the_control_loop(run_dir):
    """The simulator steps only when the autopilot answers, so its clock (asked over zenoh, off the
    flooded link: the flood's source socket fills with the autopilot's replies, so the GCS's own view
    of the time lags) shows whether the control loop kept ticking."""
    rng = random.Random(5)
    with realtime_stack(run_dir) as (stack, gcs):
        session = open_session(connect=[stack.ports.zenoh_endpoint])
        try:
            def sim_time() -> float:
                return query_json(session, sim_key(stack.vehicle, "status"), timeout_s=10.0)["t"]

            gcs.take_off()
            hover = gcs.position
            bind = ("127.0.0.1", stack.ports.gcs_bind)
            junk = garbage(gcs.mav, rng)
            unknown = bytes(gcs.mav.command_long_encode(1, 1, 42424, 0, 0, 0, 0, 0, 0, 0, 0).pack(gcs.mav))
            listing = bytes(gcs.mav.param_request_list_encode(1, 1).pack(gcs.mav))
            sent, seen = 0, [sim_time()]
            for _ in range(FLOOD_SLICES):  # look at the vehicle's clock between slices of the flood
                end = time.monotonic() + FLOOD_S / FLOOD_SLICES
                while time.monotonic() < end:  # as fast as one Python sender goes, from the partner's own socket
                    for datagram in (unknown, listing, junk[sent % len(junk)]):
                        gcs.conn.port.sendto(datagram, bind)
                    sent += 3
                seen.append(sim_time())
        finally:
            session.close()
        # behaviour, not a rate: the control loop ticked on (simulated time moved) all through the flood
        assert all(b > a for a, b in zip(seen, seen[1:])), \
            f"simulated time stood still under the flood ({sent} datagrams): {seen}"
        gcs.drain()
        gcs.sleep_sim(2.0)
        assert holding(gcs, hover) and gcs.armed, f"the vehicle left its hold: {gcs.position}"
        ack = gcs.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, wall_s=10.0)
        assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, f"no answer after the flood; {gcs.texts[-3:]}"
        assert stack.processes["autopilot"].running() and stack.processes["sitl"].running()
    assert autopilot_log_clean(stack)
