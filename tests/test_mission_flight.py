"""`quadpath fly --path mission`: the launcher uploads a mission file with pymavlink over the GCS
link, the guidance downloads it over the API link and follows the polyline through its waypoints
with the chosen follower, in lockstep; and the polyline the guidance makes of a mission."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from guidance.path_choice import mission_polyline
from guidance.paths import path_from_description
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import mavlink as M
from tools.cli import main
from tools.mission_file import MissionPlan

#: four waypoints (north, east, down), the first 3 m north of home where the vehicle takes off
WAYPOINTS = [[3.0, 0.0, -3.0], [8.0, 0.0, -3.0], [8.0, 5.0, -4.0], [3.0, 5.0, -3.0]]


def flat(points) -> list[float]:
    return [float(v) for p in points for v in p]


def test_the_path_starts_above_the_take_off_point():
    items = MissionPlan(tuple(map(tuple, WAYPOINTS))).items(Home())
    points = mission_polyline(items, Home())
    assert points[0] == pytest.approx((0.0, 0.0, 3.0), abs=1e-6)  # above home, at the first waypoint's height
    expected = [(n, -e, -d) for n, e, d in WAYPOINTS]  # NED -> paper world frame
    assert flat(points[1:]) == pytest.approx(flat(expected), abs=0.01)  # through degE7 and back
    with pytest.raises(ValueError):
        mission_polyline(items[:2], Home())  # take-off and one waypoint: no path


@pytest.mark.integration
def test_fly_a_mission_uploaded_over_the_gcs_link(run_dir, tmp_path):
    mission = tmp_path / "square.json"
    mission.write_text(json.dumps({"waypoints": WAYPOINTS, "end": "land"}))
    metrics_file = run_dir / "metrics-cli.json"
    code = main(["fly", "--follower", "nlgl", "--path", "mission", "--mission", str(mission), "--out", str(run_dir),
                 "--json", str(metrics_file)])
    metrics = json.loads(metrics_file.read_text())
    assert code == 0 and metrics["completed"], metrics.get("failure")
    assert metrics["lockstep"] is True and metrics["path"] == "mission" and len(metrics["laps"]) == 1
    assert metrics["mean_distance_m"] < 0.25 and metrics["max_distance_m"] < 1.0  # corners are cut, not lost

    record = json.loads((run_dir / "guidance.json").read_text())
    path = path_from_description(record["path_spec"])
    assert flat(path.given_waypoints) == pytest.approx(
        flat([(0.0, 0.0, 3.0)] + [(n, -e, -d) for n, e, d in WAYPOINTS]), abs=0.01)  # what was downloaded

    # the upload went over the GCS link, as a ground station's: the tlog has it, both ways
    dump = subprocess.run([sys.executable, str(Path(sys.executable).with_name("mavlogdump.py")),
                           "--types", "MISSION_COUNT,MISSION_ITEM_INT,MISSION_ACK", str(run_dir / "gcs.tlog")],
                          capture_output=True, text=True, timeout=60)
    assert dump.returncode == 0, dump.stderr
    assert sum(": MISSION_ITEM_INT {" in line for line in dump.stdout.splitlines()) == len(WAYPOINTS) + 2
    assert f"type : {M.MAV_MISSION_ACCEPTED}" in dump.stdout and "MISSION_COUNT" in dump.stdout
    assert "mission downloaded: 6 items" in (run_dir / "guidance.log").read_text()


def test_fly_refuses_a_mission_path_without_a_mission(tmp_path, capsys):
    assert main(["fly", "--path", "mission", "--out", str(tmp_path)]) == 2
    assert "--mission FILE" in capsys.readouterr().err
    (tmp_path / "bad.txt").write_text("1 2\n")
    assert main(["fly", "--path", "mission", "--mission", str(tmp_path / "bad.txt"), "--out", str(tmp_path)]) == 2
    assert "north east down" in capsys.readouterr().err
