"""Recording (MCAP) and the live view (Foxglove WebSocket): the message conversion by hand-derived
numbers, the file read back with the ``mcap`` reader, the .tlog's simulated time, and one short
lockstep flight recorded three ways (from the run folder, ``quadpath record`` over zenoh, a live
WebSocket client) whose truth log is bit-identical to the same flight unrecorded."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader
from pymavlink.dialects.v20 import common as mavlink

from guidance.registry import build_path
from quadpath_interfaces.frames import flip
from quadpath_interfaces.truth import COLUMNS, TruthLog
from tools.recording.mavlink_traffic import tlog_messages
from tools.recording.mcap_file import McapFile
from tools.recording.messages import FlightScene, Message
from tools.recording.viewer_client import SUBPROTOCOLS, ViewerClient

ROOT = Path(__file__).resolve().parents[1]
WATCHED_MAX_SPEED = 4.0  # the recorded flight's lockstep ceiling (× real time): its watchers have time to attach


def truth_row(t=0.0, ned=(1.0, 2.0, -3.0), euler=(0.0, 0.0, 0.0), wind=(0.0, 0.0, 0.0), **named) -> list[float]:
    values = dict.fromkeys(COLUMNS, 0.0)
    values.update(t=t, north=ned[0], east=ned[1], down=ned[2], roll=euler[0], pitch=euler[1], yaw=euler[2],
                  wind_n=wind[0], wind_e=wind[1], wind_d=wind[2], **named)
    return [values[c] for c in COLUMNS]


def by_topic(messages: list[Message]) -> dict[str, list[Message]]:
    out: dict[str, list[Message]] = {}
    for m in messages:
        out.setdefault(m.topic, []).append(m)
    return out


def rotate(q: dict, v) -> tuple[float, float, float]:
    """v rotated by the unit quaternion q ({x, y, z, w})."""
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    vx, vy, vz = v
    # t = 2 q_vec × v ; v' = v + w t + q_vec × t
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx)


# --- the conversion --------------------------------------------------------------------------------
def test_a_truth_row_becomes_a_record_and_a_pose_in_the_z_up_scene():
    yaw = math.radians(30.0)  # NED heading 30° (east of north): 30° clockwise seen from above
    messages = by_topic(FlightScene().truth_messages(truth_row(t=1.5, ned=(1.0, 2.0, -3.0), euler=(0.0, 0.0, yaw))))
    record = messages["/truth"][0]
    assert record.log_time_ns == 1_500_000_000 and record.body["north"] == 1.0 and set(record.body) == set(COLUMNS)
    pose = messages["/vehicle/pose"][0].body
    assert pose["timestamp"] == {"sec": 1, "nsec": 500_000_000} and pose["frame_id"] == "world"
    assert pose["pose"]["position"] == {"x": 1.0, "y": -2.0, "z": 3.0}  # north, west, up
    q = pose["pose"]["orientation"]  # z-up: the heading is -30° about +z
    assert q["w"] == pytest.approx(math.cos(-yaw / 2)) and q["z"] == pytest.approx(math.sin(-yaw / 2))
    assert q["x"] == pytest.approx(0.0) and q["y"] == pytest.approx(0.0)
    forward = rotate(q, (1.0, 0.0, 0.0))  # the nose: north-east, i.e. +x and -y in the scene
    assert forward == pytest.approx((math.cos(yaw), -math.sin(yaw), 0.0))


def test_the_wind_arrow_points_along_the_force():
    scene = FlightScene()
    east = by_topic(scene.truth_messages(truth_row(wind=(0.0, 0.5, 0.0))))
    assert east["/wind/force"][0].body == {"x": 0.0, "y": -0.5, "z": -0.0}
    arrow = east["/scene/wind"][0].body["entities"][0]["arrows"][0]
    assert rotate(arrow["pose"]["orientation"], (1.0, 0.0, 0.0)) == pytest.approx((0.0, -1.0, 0.0))
    assert arrow["shaft_length"] + arrow["head_length"] == pytest.approx(0.5)  # 1 m per N
    calm = by_topic(FlightScene().truth_messages(truth_row()))
    assert "/wind/force" not in calm and "/scene/wind" not in calm


def test_scene_and_plot_topics_follow_their_cadence_the_record_every_row():
    scene = FlightScene(scene_every_s=0.02)
    out = by_topic([m for i in range(25) for m in scene.truth_messages(truth_row(t=i * 0.004))])  # 0 .. 0.096 s
    assert len(out["/truth"]) == len(out["/vehicle/pose"]) == 25
    assert [m.log_time_ns for m in out["/plot/motors"]] == [0, 20_000_000, 40_000_000, 60_000_000, 80_000_000]
    live = FlightScene(scene_every_s=0.02, every_row=False)
    assert sum(len(live.truth_messages(truth_row(t=i * 0.004))) > 0 for i in range(25)) == 5


def test_tracking_above_the_path_by_hand():
    course = build_path("helix", {}).for_laps(1)
    gamma = course.gamma_start + 1.0
    x, y, z = course.point(gamma)
    north, east, down = flip(x, y, z)
    heading_ned = -course.heading(gamma)  # flip_yaw
    scene = FlightScene(course)
    scene._gamma = gamma - 0.05  # as if it had followed so far
    offset = 0.2  # 20 cm straight up (paper z): the helix's tangent climbs, so the distance is 0.2 cos(slope)
    tracking = by_topic(scene.truth_messages(truth_row(ned=(north, east, down - offset), euler=(0, 0, heading_ned),
                                                       vn=0.3, ve=0.4)))["/plot/tracking"][0].body
    tx, ty, tz = course.tangent(gamma)
    cos_slope = math.hypot(tx, ty) / math.sqrt(tx * tx + ty * ty + tz * tz)
    assert tracking["distance_m"] == pytest.approx(offset * cos_slope, rel=1e-3)
    # the closest point lies offset·sin(slope) further along, where the heading has turned by that arc's
    # horizontal part over the 3 m radius: the vehicle's yaw lags it by offset·sin·cos / 3 rad
    assert tracking["yaw_error_deg"] == pytest.approx(-math.degrees(offset * math.sqrt(1 - cos_slope ** 2)
                                                                    * cos_slope / 3.0), rel=1e-3)
    assert tracking["speed_mps"] == pytest.approx(0.5)


def test_the_follower_status_puts_the_virtual_target_on_the_path():
    course = build_path("helix", {}).for_laps(1)
    out = by_topic(FlightScene(course).guidance_status({"t": 2.0, "phase": "follow", "gamma": 1.0, "gamma_vtp": 1.5}))
    target = out["/follower/status"][0].body["target"]
    assert (target["x"], target["y"], target["z"]) == pytest.approx(course.point(1.5))
    sphere = out["/scene/target"][0].body["entities"][0]["spheres"][0]
    assert sphere["pose"]["position"] == target and out["/scene/target"][0].log_time_ns == 2_000_000_000


# --- the file --------------------------------------------------------------------------------------
def read_mcap(path: Path):
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        messages = [(channel.topic, schema.name, message.log_time, json.loads(message.data))
                    for schema, channel, message in reader.iter_messages(log_time_order=True)]
    return summary, messages


def test_the_mcap_file_reads_back_with_schemas_counts_and_times(tmp_path):
    path = tmp_path / "x.mcap"
    sink = McapFile(path, {"run": "test"})
    scene = FlightScene(build_path("helix", {}).for_laps(1))
    sink.write_all(scene.path_messages(0.0))
    for i in range(10):
        sink.write_all(scene.truth_messages(truth_row(t=i * 0.004, q=math.nan)))
    sink.close()
    summary, messages = read_mcap(path)
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts["/truth"] == counts["/vehicle/pose"] == 10 and counts["/scene/path"] == 1
    schemas = {summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert {"foxglove.PoseInFrame", "foxglove.SceneUpdate", "foxglove.FrameTransform"} <= schemas
    assert all(c.message_encoding == "json" for c in summary.channels.values())
    assert summary.statistics.message_start_time == 0 and summary.statistics.message_end_time == 36_000_000
    truths = [body for topic, _, _, body in messages if topic == "/truth"]
    assert truths[3]["t"] == 0.012 and truths[3]["q"] is None  # NaN is not JSON: null


def test_a_campaigns_run_folders_get_their_recordings(tmp_path):
    """``experiment --record``: each run folder with a truth log and a flight record gets flight.mcap,
    every truth row once, the course once (a campaign run has no tlog: no MAVLink channel)."""
    from quadpath_interfaces.flight_record import FlightRecord
    from quadpath_interfaces.truth import TruthLogWriter
    from tools.cli import record_runs

    course = build_path("helix", {}).for_laps(1)
    for name, rows in (("a", 50), ("b", 80)):
        run = tmp_path / "steady" / "runs" / name
        writer = TruthLogWriter(run / "truth.bin", {"airframe": "table5"})
        for i in range(rows):
            writer.append(truth_row(t=10.0 + i * 0.004))
        writer.close()
        FlightRecord("nlgl", "helix", course.spec(), course.lap_gamma, 50.0, True, "done").write(run / "guidance.json")
    (tmp_path / "steady" / "runs" / "c").mkdir()  # no logs: nothing to record
    record_runs(tmp_path)
    for name, rows in (("a", 50), ("b", 80)):
        summary, messages = read_mcap(tmp_path / "steady" / "runs" / name / "flight.mcap")
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        assert counts["/truth"] == rows and counts["/scene/path"] == 1 and counts["/path"] == 1
        assert not any(topic.startswith("/mavlink") for topic in counts)
        assert summary.statistics.message_start_time == 10_000_000_000
        assert summary.statistics.message_end_time == 10_000_000_000 + (rows - 1) * 4_000_000
    assert not (tmp_path / "steady" / "runs" / "c" / "flight.mcap").exists()


def build_frame(msg, sysid=1, compid=1) -> bytes:
    link = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return bytes(msg.pack(link))


def test_tlog_frames_get_simulated_time_from_the_vehicles_stamps(tmp_path):
    """Frames at wall 10 s and 12 s carry time_boot_ms 100 and 300 ms: a HEARTBEAT written at wall
    11 s is at 200 ms simulated; a GCS's frame (system 255) at 11.5 s at 250 ms."""
    att = lambda ms: mavlink.MAVLink_attitude_message(ms, 0.1, 0, 0, 0, 0, 0)
    heartbeat = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3)
    records = [(10_000_000, build_frame(att(100))), (11_000_000, build_frame(heartbeat)),
               (11_500_000, build_frame(heartbeat, 255, 190)), (12_000_000, build_frame(att(300)))]
    tlog = tmp_path / "gcs.tlog"
    tlog.write_bytes(b"".join(struct.pack(">Q", wall) + frame for wall, frame in records) + b"\x00\x01")  # cut short
    out = by_topic(tlog_messages(tlog))
    assert [m.log_time_ns for m in out["/mavlink/gcs/ATTITUDE"]] == [100_000_000, 300_000_000]
    assert [m.log_time_ns for m in out["/mavlink/gcs/HEARTBEAT"]] == [200_000_000, 250_000_000]
    assert out["/mavlink/gcs/ATTITUDE"][0].body["roll"] == pytest.approx(0.1)
    raw = out["/mavlink/gcs/raw"]
    assert len(raw) == 4 and [r.body["from_vehicle"] for r in raw] == [True, True, False, True]
    assert raw[0].body["frame_hex"] == records[0][1].hex() and raw[0].body["name"] == "ATTITUDE"


# --- one short flight, recorded three ways --------------------------------------------------------
class Attached:
    """A monitor of tools.flight.fly: ``quadpath record`` over zenoh and a WebSocket client on the live view."""

    def __init__(self, stack, out: Path, watch_port: int):
        env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
        self.recorder = subprocess.Popen(
            [sys.executable, "-m", "tools.cli", "record", str(out), "--zenoh", stack.ports.zenoh_endpoint,
             "--vehicle", stack.vehicle, "--duration", "3", "--wall-timeout", "90"],
            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.client = ViewerClient.watching(watch_port)

    def poll(self) -> None:
        pass

    def close(self) -> None:
        self.client.close()
        try:
            self.output = self.recorder.communicate(timeout=60)[0]
        finally:
            if self.recorder.poll() is None:
                self.recorder.kill()
                self.recorder.wait(5)


@pytest.mark.integration
def test_a_recorded_and_watched_flight_flies_as_an_unrecorded_one(tmp_path):
    from tools.flight import FlightConfig, fly
    from tools.launch import free_port

    # from the ground and at most 4× real time: the attached recorder, started beside the flight, needs 3
    # simulated s of truth after it connects (a hover start's 9 s flight was once over by then, on a busy
    # machine; a fast one flies the ground start's 28 s in 1.5 wall s)
    cfg = FlightConfig(follower="nlgl", laps=0.05)
    plain = fly(cfg, tmp_path / "plain")
    assert plain["completed"], plain.get("failure")
    attached = []
    watch_port = free_port(__import__("socket").SOCK_STREAM)
    recorded = fly(dataclasses.replace(cfg, max_speed=WATCHED_MAX_SPEED), tmp_path / "recorded",
                   mcap=tmp_path / "recorded" / "flight.mcap", watch_port=watch_port,
                   monitor=lambda stack: attached.append(Attached(stack, tmp_path / "attached.mcap", watch_port))
                   or attached[-1])
    assert recorded["completed"], recorded.get("failure")
    # the recorders and the viewer only listened: the flight is the same, bit for bit
    assert (tmp_path / "plain" / "truth.bin").read_bytes() == (tmp_path / "recorded" / "truth.bin").read_bytes()

    truth = TruthLog.read(tmp_path / "recorded" / "truth.bin")
    summary, messages = read_mcap(tmp_path / "recorded" / "flight.mcap")
    counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
    assert counts["/truth"] == counts["/vehicle/pose"] == len(truth)
    assert counts["/scene/path"] == counts["/path"] == 1
    assert counts["/follower/status"] >= 10 and counts["/autopilot/status"] >= 10  # 10 Hz over seconds
    assert counts["/mavlink/gcs/HEARTBEAT"] >= 10 and counts["/mavlink/gcs/raw"] > counts["/mavlink/gcs/ATTITUDE"]
    t0_ns, t1_ns = round(truth["t"][0] * 1e9), round(truth["t"][-1] * 1e9)
    # the API link too: the guidance's setpoints (NLGL: body velocity, altitude, yaw; mask 2531), the state it got
    setpoints = [(t, b) for topic, _, t, b in messages if topic == "/mavlink/api/SET_POSITION_TARGET_LOCAL_NED"]
    assert len(setpoints) >= 10 and any(b["type_mask"] == 2531 for _, b in setpoints)
    assert all(t0_ns <= t <= t1_ns + 4_000_000 for t, _ in setpoints)
    assert counts["/mavlink/api/ODOMETRY"] >= 10 and counts["/mavlink/api/raw"] > len(setpoints)
    times = [t for topic, _, t, _ in messages if topic == "/truth"]
    assert times[0] == t0_ns and times[-1] == t1_ns
    assert summary.statistics.message_start_time == t0_ns and summary.statistics.message_end_time <= t1_ns + 4_000_000
    poses = [body for topic, _, _, body in messages if topic == "/vehicle/pose"]
    i = len(poses) // 2
    p = poses[i]["pose"]["position"]
    assert (p["x"], p["y"], p["z"]) == flip(truth["north"][i], truth["east"][i], truth["down"][i])
    status = next(b for topic, _, _, b in messages if topic == "/follower/status" and b.get("phase") == "follow")
    assert status["gamma"] is not None and "target" in status

    # quadpath record, attached over zenoh: 3 simulated seconds of truth, rows 4 ms apart
    out = attached[0].output
    assert attached[0].recorder.returncode == 0, out
    summary, messages = read_mcap(tmp_path / "attached.mcap")
    t = [body["t"] for topic, _, _, body in messages if topic == "/truth"]
    assert t[-1] - t[0] >= 3.0 and len(t) == round((t[-1] - t[0]) / 0.004) + 1
    row = truth.data[round((t[0] - truth["t"][0]) / 0.004)]
    assert [b for topic, _, _, b in messages if topic == "/truth"][0]["north"] == row[1]

    # the live view: advertised channels and messages on the scene and a plot topic
    client = attached[0].client
    assert client.error is None and client.subprotocol in SUBPROTOCOLS
    topics = {c["topic"] for c in client.channels.values()}
    assert {"/scene/path", "/vehicle/pose", "/scene/trail", "/plot/tracking", "/plot/motors"} <= topics
    assert client.received.get("/scene/vehicle", 0) > 0 and client.received.get("/plot/tracking", 0) > 0
    assert client.received.get("/scene/path", 0) >= 1  # re-sent to the late subscriber
