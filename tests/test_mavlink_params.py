"""The parameter protocol (compat facts §6): the whole list, byte-wise encoding, PARAM_VALUE for every
read, list item and set (a refused set too, carrying the value in force), PARAM_ERROR for what does
not exist, and a changed gain steering the vehicle at once, in flight."""

from __future__ import annotations

import math
import struct

import pytest

from autopilot.params import ParamStore, decode_value, encode_value, flight_params, load_gains
from quadpath_interfaces.mavlink import mavlink as M
from tests.mavlink_gcs import CHANGE_MODE_FLAG, NAN, Gcs, realtime_stack

REAL32, INT32 = M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32
REQUIRED = ("QP_ROLL_KP", "QP_PITCH_KD", "QP_YAW_KI", "QP_ALT_KP", "QP_ALT_IMAX", "QP_VEL_KP", "QP_POS_KP",
            "QP_TILT_MAX", "MPC_XY_VEL_MAX", "MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "QP_OFB_HOLD_T", "COM_DISARM_LAND",
            "MAV_SYS_ID", "MAV_COMP_ID", "MAV_TYPE")


def bytewise_int(value: float) -> int:
    return struct.unpack("<i", struct.pack("<f", value))[0]


def test_bytewise_encoding_round_trips_every_integer_type():
    store = ParamStore(load_gains() + flight_params(50.0, 7))
    assert bytewise_int(encode_value(store.specs["MAV_SYS_ID"], 7.0)) == 7
    for kind, fmt, value in ((M.MAV_PARAM_TYPE_INT8, "<b", -5), (M.MAV_PARAM_TYPE_UINT8, "<B", 200),
                             (M.MAV_PARAM_TYPE_INT16, "<h", -30000), (M.MAV_PARAM_TYPE_UINT16, "<H", 60000),
                             (INT32, "<i", -123456), (M.MAV_PARAM_TYPE_UINT32, "<I", 3_000_000_000)):
        raw = struct.pack(fmt, value).ljust(4, b"\0")
        assert decode_value(kind, struct.unpack("<f", raw)[0]) == value, kind
    assert decode_value(REAL32, 2.5) == 2.5
    assert math.isnan(decode_value(M.MAV_PARAM_TYPE_REAL64, 2.5))  # cannot travel in a float: refused


def read_list(gcs: Gcs) -> dict[str, object]:
    gcs.drain()
    gcs.mav.param_request_list_send(1, 1)
    values = {}
    first = gcs.wait_message("PARAM_VALUE")
    assert first is not None, "no answer to PARAM_REQUEST_LIST"
    values[first.param_id] = first
    while len(values) < first.param_count:
        msg = gcs.wait_message("PARAM_VALUE", wall_s=2.0)
        assert msg is not None, f"list stopped at {len(values)} of {first.param_count}"
        values[msg.param_id] = msg
    return values


@pytest.mark.integration
def test_list_read_and_set(run_dir):
    with realtime_stack(run_dir) as (stack, gcs):
        values = read_list(gcs)
        count = len(values)
        assert {m.param_count for m in values.values()} == {count}
        assert sorted(m.param_index for m in values.values()) == list(range(count))
        for name in REQUIRED:
            assert name in values, name
        assert values["MIS_TAKEOFF_ALT"].param_type == REAL32 and values["MIS_TAKEOFF_ALT"].param_value == 2.5
        assert values["COM_OF_LOSS_T"].param_value == 1.0
        for name, expected in (("MAV_SYS_ID", 1), ("MAV_COMP_ID", 1), ("MAV_TYPE", M.MAV_TYPE_QUADROTOR)):
            assert values[name].param_type == INT32 and bytewise_int(values[name].param_value) == expected

        # reads by name and by index give the list's answer
        gcs.mav.param_request_read_send(1, 1, b"QP_ALT_KI", -1)
        by_name = gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "QP_ALT_KI")
        assert by_name.param_value == pytest.approx(1.1) and by_name.param_index == values["QP_ALT_KI"].param_index
        gcs.mav.param_request_read_send(1, 1, b"", values["MAV_TYPE"].param_index)
        assert gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "MAV_TYPE") is not None

        # a set is answered with the new value, on every link
        api = Gcs(stack.ports.api_remote)
        try:
            gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 3.5, REAL32)
            echo = gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
            assert echo.param_value == 3.5 and echo.param_type == REAL32
            assert api.wait_message("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 3.5
        finally:
            api.close()
        gcs.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
        assert gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 3.5

        # refused sets: the value in force, then PARAM_ERROR with the reason, and a STATUSTEXT
        refusals = ((b"MAV_SYS_ID", struct.unpack("<f", struct.pack("<i", 5))[0], INT32, M.MAV_PARAM_ERROR_READ_ONLY),
                    (b"MIS_TAKEOFF_ALT", 1e6, REAL32, M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE),
                    (b"MIS_TAKEOFF_ALT", NAN, REAL32, M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE))
        for name, value, kind, error in refusals:
            gcs.mav.param_set_send(1, 1, name, value, kind)
            text = name.decode()
            now = gcs.wait_message("PARAM_VALUE", lambda m, n=text: m.param_id == n)
            assert now is not None, name
            why = gcs.wait_message("PARAM_ERROR")
            assert why is not None and why.param_id == name.decode() and why.error == error
        assert bytewise_int(values["MAV_SYS_ID"].param_value) == 1
        gcs.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
        assert gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT").param_value == 3.5
        assert any("Param set refused" in t for t in gcs.texts)

        # what does not exist
        gcs.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, REAL32)
        why = gcs.wait_message("PARAM_ERROR")
        assert why.param_id == "NO_SUCH_PARAM" and why.error == M.MAV_PARAM_ERROR_DOES_NOT_EXIST
        gcs.mav.param_request_read_send(1, 1, b"", count + 10)
        why = gcs.wait_message("PARAM_ERROR")
        assert why.param_index == count + 10 and why.error == M.MAV_PARAM_ERROR_DOES_NOT_EXIST
        gcs.sleep_sim(2.0)  # a requester gets a list at most every LIST_MIN_INTERVAL_S (no flood amplification)
        assert len(read_list(gcs)) == count  # unchanged, and a list is answered again


@pytest.mark.integration
def test_a_gain_change_takes_effect_in_flight(run_dir):
    """QP_POS_KP turns position error into velocity demand: at 0 a reposition goes nowhere, put back
    it flies there at once."""
    with realtime_stack(run_dir) as (stack, gcs):
        gcs.take_off()
        gcs.mav.param_set_send(1, 1, b"QP_POS_KP", 0.0, REAL32)
        assert gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "QP_POS_KP").param_value == 0.0
        x0, y0, z0 = gcs.position
        target = (x0 + 4.0, y0, z0)
        assert gcs.result(M.MAV_CMD_DO_REPOSITION, -1, CHANGE_MODE_FLAG, 0, NAN, (x0 + 4.0) * 1e4, y0 * 1e4, z0,
                          frame=M.MAV_FRAME_LOCAL_NED) == M.MAV_RESULT_ACCEPTED
        gcs.sleep_sim(4.0)
        assert math.dist(gcs.position, (x0, y0, z0)) < 0.2, "moved without a position gain"
        gcs.mav.param_set_send(1, 1, b"QP_POS_KP", 1.0, REAL32)
        assert gcs.wait_sim(lambda g: math.dist(g.position, target) < 0.3, 15.0), gcs.position
