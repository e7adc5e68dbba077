"""The mission protocol (upload, download, clear of MISSION_ITEM_INT; MISSION_COUNT 0 when empty) and
AUTO.MISSION: the autopilot flies take-off, waypoints and the landing or return itself, reporting
MISSION_CURRENT and MISSION_ITEM_REACHED."""

from __future__ import annotations

import math

import pytest

from autopilot.mission import MissionItem
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from tests.mavlink_gcs import Gcs, realtime_stack
from tools.mission_file import MissionPlan, load_mission

SQUARE = MissionPlan(((0.0, 0.0, -3.0), (6.0, 0.0, -3.0), (6.0, 6.0, -4.0), (0.0, 6.0, -3.0)))
FIELDS = ("seq", "frame", "command", "param1", "param2", "param3", "param4", "x", "y", "z", "mission_type")


def same(a, b) -> bool:
    return all(getattr(a, f) == getattr(b, f) or (f.startswith("param") and math.isnan(getattr(a, f))
                                                  and math.isnan(getattr(b, f))) for f in FIELDS)


def upload(gcs: Gcs, items: list, mission_type: int = M.MAV_MISSION_TYPE_MISSION):
    """As QGroundControl does: MISSION_COUNT, answer each request, return the MISSION_ACK."""
    gcs.drain()
    gcs.mav.mission_count_send(1, 1, len(items), mission_type)
    for _ in range(len(items) + 1):
        msg = None
        for _ in range(100):  # 5 wall s
            msg = gcs.recv(0.05)
            if msg is not None and msg.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK"):
                break
        assert msg is not None and msg.get_type() in ("MISSION_REQUEST_INT", "MISSION_ACK"), "the upload stalled"
        if msg.get_type() == "MISSION_ACK":
            return msg
        gcs.mav.send(items[msg.seq])
    raise AssertionError("more requests than items")


def download(gcs: Gcs, request: str = "MISSION_REQUEST_INT") -> list:
    gcs.drain()
    gcs.mav.mission_request_list_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
    count = gcs.wait_message("MISSION_COUNT").count
    items = []
    reply = "MISSION_ITEM_INT" if request == "MISSION_REQUEST_INT" else "MISSION_ITEM"
    for seq in range(count):
        if request == "MISSION_REQUEST_INT":
            gcs.mav.mission_request_int_send(1, 1, seq, M.MAV_MISSION_TYPE_MISSION)
        else:
            gcs.mav.mission_request_send(1, 1, seq, M.MAV_MISSION_TYPE_MISSION)
        items.append(gcs.wait_message(reply, lambda m, s=seq: m.seq == s))
        assert items[-1] is not None, f"no {reply} {seq}"
    if count:
        gcs.mav.mission_ack_send(1, 1, M.MAV_MISSION_ACCEPTED, M.MAV_MISSION_TYPE_MISSION)
    return items


def test_mission_files_read_json_and_text(tmp_path):
    (tmp_path / "m.json").write_text('{"waypoints": [[0, 0, -3], [6, 0, -3]], "end": "rtl"}')
    (tmp_path / "m.txt").write_text("# north east down\n0 0 -3\n6 0 -3   # second\nend none\n")
    assert load_mission(tmp_path / "m.json") == MissionPlan(((0, 0, -3), (6, 0, -3)), "rtl")
    assert load_mission(tmp_path / "m.txt") == MissionPlan(((0, 0, -3), (6, 0, -3)), "none")
    for bad in ('{"waypoints": [[0, 0, -3]]}', '{"waypoints": [[0, 0, 3], [1, 0, -3]]}', "0 0\n", "{nope"):
        (tmp_path / "bad").write_text(bad)
        with pytest.raises(ValueError):
            load_mission(tmp_path / "bad")
    items = SQUARE.items(Home())
    commands = [m.command for m in items]
    assert commands == [M.MAV_CMD_NAV_TAKEOFF] + [M.MAV_CMD_NAV_WAYPOINT] * 4 + [M.MAV_CMD_NAV_LAND]
    assert all(MissionItem.from_message(m).check() is None for m in items)


@pytest.mark.integration
def test_upload_download_and_clear(run_dir):
    items = SQUARE.items(Home())
    with realtime_stack(run_dir) as (stack, gcs):
        assert download(gcs) == []  # MISSION_COUNT 0 when empty
        assert gcs.wait_message("MISSION_CURRENT").mission_state == M.MISSION_STATE_NO_MISSION

        ack = upload(gcs, items)
        assert ack.type == M.MAV_MISSION_ACCEPTED and (ack.target_system, ack.target_component) == (255, 190)
        back = download(gcs)
        assert len(back) == len(items) and all(same(a, b) for a, b in zip(back, items))
        floats = download(gcs, "MISSION_REQUEST")  # the deprecated float protocol still answers
        assert [m.command for m in floats] == [m.command for m in items]
        assert floats[1].x == pytest.approx(items[1].x * 1e-7, abs=1e-5)  # degrees in a float32
        current = gcs.wait_message("MISSION_CURRENT")
        assert (current.total, current.mission_state) == (len(items), M.MISSION_STATE_NOT_STARTED)

        # refused uploads keep the mission there was
        fence = upload(gcs, items[:1], M.MAV_MISSION_TYPE_FENCE)
        assert fence.type == M.MAV_MISSION_UNSUPPORTED
        servo = M.MAVLink_mission_item_int_message(1, 1, 1, M.MAV_FRAME_MISSION, M.MAV_CMD_DO_SET_SERVO, 0, 1,
                                                   1, 1500, 0, 0, 0, 0, 0, 0)
        assert upload(gcs, [items[0], servo]).type == M.MAV_MISSION_UNSUPPORTED
        gcs.drain()
        gcs.mav.mission_count_send(1, 1, 65535, M.MAV_MISSION_TYPE_MISSION)
        assert gcs.wait_message("MISSION_ACK").type == M.MAV_MISSION_NO_SPACE
        assert len(download(gcs)) == len(items)
        assert any("Mission refused" in t for t in gcs.texts)

        gcs.drain()
        gcs.mav.mission_clear_all_send(1, 1, M.MAV_MISSION_TYPE_MISSION)
        assert gcs.wait_message("MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
        assert download(gcs) == []


@pytest.mark.integration
@pytest.mark.parametrize("end", ["land", "rtl"])
def test_auto_mission_flies_the_waypoints(run_dir, end):
    plan = MissionPlan(SQUARE.waypoints, end)
    items = plan.items(Home())
    with realtime_stack(run_dir, "--param", "RTL_RETURN_ALT=3") as (stack, gcs):
        assert upload(gcs, items).type == M.MAV_MISSION_ACCEPTED
        assert gcs.set_mode(FlightMode.MISSION) == M.MAV_RESULT_ACCEPTED  # on the ground, disarmed
        gcs.recording = {"MISSION_ITEM_REACHED", "MISSION_CURRENT", "LOCAL_POSITION_NED"}
        assert gcs.result(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED  # and it goes
        assert gcs.wait_sim(lambda g: g.armed, 2.0)
        assert gcs.wait_sim(lambda g: not g.armed, 90.0), f"still flying: {gcs.position}, {gcs.texts}"
        log = gcs.log
    reached = [m.seq for _, m in log if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == list(range(len(items)))
    states = {m.mission_state for _, m in log if m.get_type() == "MISSION_CURRENT"}
    assert M.MISSION_STATE_ACTIVE in states and M.MISSION_STATE_COMPLETE in states
    track = [(m.x, m.y, m.z) for _, m in log if m.get_type() == "LOCAL_POSITION_NED"]
    for waypoint in plan.waypoints:
        assert min(math.dist(p, waypoint) for p in track) < 0.5 + 0.1, waypoint  # NAV_ACC_RAD
    landing = plan.waypoints[-1][:2] if end == "land" else (0.0, 0.0)
    assert math.dist(track[-1][:2], landing) < 0.2 and abs(track[-1][2]) < 0.05
