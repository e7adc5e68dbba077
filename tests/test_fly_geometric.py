"""Integration: the three programs over real UDP, in lockstep, flying the paper's helix with the two
geometric followers (issue 2's acceptance figures), determinism, and the offboard-loss failsafe."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np
import pytest

from quadpath_interfaces.bus import guidance_status_key, open_session
from quadpath_interfaces.signing import SigningKey, write_key
from quadpath_interfaces.truth import TruthLog
from tools.flight import FlightConfig, fly
from tools.launch import Stack

pytestmark = pytest.mark.integration

PAPER_LAP_S = 40.38
PAPER_SPEED = 0.4897


# NLGL from a hover at the path's start to a hover at its end, as the paper's simulations fly; Carrot
# takes off from the ground and lands, as a real vehicle does
@pytest.mark.parametrize(("follower", "start", "finish"), [("nlgl", "hover", "hover"), ("carrot", "ground", "land")])
def test_two_helix_laps_match_the_paper(follower, start, finish, run_dir):
    m = fly(FlightConfig(follower=follower, laps=2, start=start, finish=finish), run_dir)
    assert m["completed"], m.get("failure")
    assert len(m["laps"]) == 2
    assert m["mean_distance_m"] < 0.03  # paper: ~0.02 m
    assert m["mean_abs_yaw_error_deg"] < 4.0  # paper: 2.7°
    assert m["lap_time_s"] == pytest.approx(PAPER_LAP_S, rel=0.05)
    assert m["mean_speed_mps"] == pytest.approx(PAPER_SPEED, rel=0.05)
    assert m["gamma_travelled"] == pytest.approx(6.2832, abs=0.01)
    assert m["lockstep"] is True and m["realtime_factor"] > 0.0  # measured; how fast is `quadpath bench`'s question
    for key in ("follower", "path", "completed", "lap_time_s", "mean_distance_m", "max_distance_m",
                "mean_abs_yaw_error_deg", "mean_speed_mps", "gamma_travelled", "control_effort",
                "compute_us_mean", "sim_time_s", "wall_time_s", "realtime_factor", "lockstep", "seed"):
        assert key in m
    truth = TruthLog.read(run_dir / "truth.bin")
    events = m["events_s"]
    if start == "hover":  # placed at the path start (3, 0, 3), hovering; taken over at once, no take-off
        assert (truth["north"][0], truth["east"][0], truth["down"][0]) == (3.0, 0.0, -3.0)
        assert truth["on_ground"][0] == 0.0 and truth["armed"][1] == 1.0  # armed from the first control tick
        early = truth["t"] < events["follow"] + 1.0
        assert np.abs(truth["down"][early] + 3.0).max() < 0.01  # no sag while it was taken over
        assert "takeoff" not in events and "settle" not in events and events["follow"] <= 0.04 + 1e-9
    else:
        assert truth["on_ground"][0] == 1.0 and events["takeoff"] < events["settle"] < events["follow"]
    if finish == "hover":  # the run ended at the answer that completed the laps, in the air, armed
        assert "land" not in events and truth["t"][-1] == pytest.approx(events["done"], abs=1e-9)
        assert truth["armed"][-1] == 1.0 and -truth["down"][-1] > 14.0  # two laps of the helix climb 12.6 m
        assert m["sim_time_s"] == pytest.approx(events["done"] + 0.004, abs=1e-6)  # one HIL step past it
    else:
        assert truth["armed"][-1] == 0.0 and truth["on_ground"][-1] == 1.0  # landed and disarmed


@pytest.mark.timeout(900)  # three flights, one of them beside a busy core
def test_same_seed_gives_bit_identical_truth_logs(tmp_path):
    """Lockstep determinism, ArduPilot style: the same flight under other wall-clock conditions — no
    spinning in the lockstep waits, a busy core, a companion that answers 3 ms late, MAVLink 2 signing
    on every link (other bytes, wall-clock timestamps) — gives the same bytes.  Another seed gives
    other bytes."""
    cfg = FlightConfig(follower="carrot", laps=0.2, wind="paper", seed=11)  # the take-off, settle, a part of a lap
    digests = []
    first = fly(cfg, tmp_path / "run0")
    assert first["completed"], first.get("failure")
    digests.append(hashlib.sha256((tmp_path / "run0" / "truth.bin").read_bytes()).hexdigest())
    key_file = tmp_path / "signing.key"
    write_key(key_file, SigningKey.generate())
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])  # one core busy for the whole flight
    try:
        other_wall = fly(replace(cfg, spin_us=0.0, answer_delay_ms=3.0, signing_key=str(key_file)), tmp_path / "run1")
    finally:
        hog.kill()
        hog.wait(10)
    assert other_wall["completed"], other_wall.get("failure")
    digests.append(hashlib.sha256((tmp_path / "run1" / "truth.bin").read_bytes()).hexdigest())
    assert digests[0] == digests[1]
    signed = json.loads((tmp_path / "run1" / "autopilot.json").read_text())
    assert signed["signing"] and signed["links"]["api"]["rx"] > 1000  # the guidance's signed answers, all taken
    assert signed["links"]["api"]["signing_rejected"] == {"unsigned": 0, "bad_signature": 0, "replay": 0}
    # another seed, other rows from the first one on (its wind): 15 simulated s show it
    capped = fly(replace(cfg, seed=12, max_sim_time_s=15.0), tmp_path / "other")
    # the guidance knows the simulator stops at the limit: its last answer leaves lockstep (no wait for
    # telemetry that never comes) and the record says why the flight ended
    assert not capped["completed"] and capped["failure"].endswith("simulated time limit 15.0 s")
    assert capped["guidance_exit_code"] == 1
    other = TruthLog.read(tmp_path / "other" / "truth.bin").data
    same = TruthLog.read(tmp_path / "run0" / "truth.bin").data
    assert len(other) > 3000 and other.dtype == same.dtype
    assert (other != same[:len(other)]).any(axis=1).all()


def test_killing_the_guidance_leaves_the_vehicle_landed_and_disarmed(run_dir, ground_station_factory):
    with Stack(run_dir) as stack:
        p = stack.ports
        stack.start_sitl("--spawn", "3,0,0", "--spawn-yaw-deg", "-90", "--truth-log", str(run_dir / "truth.bin"),
                         "--end-after-disarm", "1", "--max-sim-time", "400")
        stack.start_autopilot("--lockstep-wait-client", "60")
        gs = ground_station_factory(p.gcs_remote)
        stack.start_guidance("--follower", "nlgl", "--laps", "2")
        session = open_session(connect=[p.zenoh_endpoint])
        status = {}
        sub = session.declare_subscriber(guidance_status_key(stack.vehicle),
                                         lambda s: status.update(json.loads(s.payload.to_bytes())))
        deadline = time.monotonic() + 120
        while not (status.get("phase") == "follow" and status.get("gamma", 0) > 1.0):
            assert time.monotonic() < deadline, f"never reached the path: {status}"
            assert stack.processes["guidance"].running(), stack.processes["guidance"].tail()
            gs.pump(0.1)
        sub.undeclare()
        session.close()
        stack.processes["guidance"].popen.kill()  # no goodbye: the offboard client just dies
        stack.processes["guidance"].wait(5)
        landed = gs.wait_until(lambda g: g.armed is False and g.landed_state == 1, sim_timeout_s=60.0)
        assert landed, f"armed={gs.armed} landed_state={gs.landed_state} texts={gs.texts}"
        assert any("offboard lost" in t for t in gs.texts)
        assert any("landing" in t.lower() for t in gs.texts)
        assert stack.processes["sitl"].wait(30) == 0  # it ends 1 s (simulated) after the disarm
        assert stack.processes["autopilot"].running()
    truth = TruthLog.read(run_dir / "truth.bin")
    assert truth["armed"][-1] == 0.0 and truth["on_ground"][-1] == 1.0
    assert -truth["down"].min() > 3.0  # it really was flying the helix when the client died
