"""Several vehicles in one world, flown end to end: one simulator steps three vehicles on one clock,
each with its own autopilot and guidance (7 processes).

* Without wind nothing couples them, and each vehicle flies in its own local frame (its origin moved
  along the row), so each must fly *exactly* what one vehicle alone flies — the same truth rows, bit
  for bit, hence the same metrics — and the minimum separation is the spacing itself.  Exact, not to a
  tolerance: the local-frame arithmetic is the same operations on the same numbers; only the origin,
  added for the separation, differs (so the fleet's flight is as deterministic as a single one).
* One pymavlink ground station on the shared GCS port hears system ids 1, 2 and 3; killing one
  vehicle's guidance sends only that vehicle into its offboard-loss failsafe while the others fly on
  in OFFBOARD.
Short flights: the helix for a twentieth of a lap after the take-off, or a 4 m line at 2 m."""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace

import numpy as np
import pytest

from quadpath_interfaces.bus import guidance_status_key, open_session
from quadpath_interfaces.fleet import origins_ned
from quadpath_interfaces.px4 import FlightMode
from quadpath_interfaces.truth import TruthLog
from tests.mavlink_gcs import Gcs
from tools.cli import main as quadpath
from tools.flight import FlightConfig, fly
from tools.launch import Stack

pytestmark = pytest.mark.integration

#: the keys a single flight's metrics must share with each vehicle's: all but what the wall clock measured
WALL_KEYS = {"wall_time_s", "realtime_factor", "run_dir", "physics_us_per_step", "compute_us_mean", "compute_us"}


def test_three_vehicles_fly_each_exactly_as_one_alone(tmp_path):
    alone_cfg = FlightConfig(follower="nlgl", path="helix", laps=0.05, start="hover", finish="hover",
                             gcs_streams=False)
    alone = fly(alone_cfg, tmp_path / "alone")
    assert alone["completed"], alone.get("failure")
    fleet_cfg = replace(alone_cfg, vehicles=3)
    fleet = fly(fleet_cfg, tmp_path / "fleet")
    assert fleet["completed"] and fleet["vehicle_count"] == 3, fleet
    solo_truth = TruthLog.read(tmp_path / "alone" / "truth.bin")
    for i, (name, m) in enumerate(zip(("quad0", "quad1", "quad2"), fleet["vehicles"])):
        assert m["vehicle"] == name and m["completed"]
        assert {k: v for k, v in m.items() if k not in WALL_KEYS | {"vehicle"}} == \
            {k: v for k, v in alone.items() if k not in WALL_KEYS}
        assert m["compute_us"]["calls"] == alone["compute_us"]["calls"]  # the same follower calls (their µs are wall)
        truth = TruthLog.read(tmp_path / "fleet" / f"truth_{name}.bin")
        assert np.array_equal(truth.data, solo_truth.data)  # every row, every column, bit for bit
        assert truth.header["fleet"]["origin_ned"] == list(origins_ned(3, 3.0, math.radians(
            fleet_cfg.row_bearing_deg()))[i])
    # identical flights 3 m apart: the separation is the spacing at every instant, and nobody touches
    assert fleet["min_separation_m"] == pytest.approx(3.0, abs=1e-9) and fleet["contacts"] == []
    assert not (tmp_path / "fleet" / "truth.bin").exists()
    # determinism needs no third flight: one vehicle alone (3 processes) and each of three in one world
    # (7 processes, other wake-ups, other timing) already gave the same rows, bit for bit


class FleetGcs(Gcs):
    """A ground station on the shared port that keeps each system's last HEARTBEAT and STATUSTEXTs."""

    def __init__(self, port: int):
        super().__init__(port)
        self.heartbeats: dict[int, object] = {}
        self.said: dict[int, list[str]] = {}

    def _note(self, msg) -> None:
        super()._note(msg)
        kind, system = msg.get_type(), msg.get_srcSystem()
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            self.heartbeats[system] = msg
        elif kind == "STATUSTEXT":
            self.said.setdefault(system, []).append(msg.text)

    def mode(self, system: int) -> int | None:
        hb = self.heartbeats.get(system)
        return None if hb is None else hb.custom_mode

    def armed(self, system: int) -> bool:
        hb = self.heartbeats.get(system)
        return hb is not None and bool(hb.base_mode & 128)  # MAV_MODE_FLAG_SAFETY_ARMED


def test_killing_one_guidance_fails_safe_that_vehicle_only(run_dir):
    line = {"start": [0.0, 0.0, 2.0], "length_m": 12.0}  # the others keep following while the victim lands
    cfg = FlightConfig(path="line", path_set=line, laps=1, vehicles=3)
    (north, east, down), yaw_deg = cfg.spawn()
    with Stack(run_dir, names=cfg.names(), row_bearing_deg=cfg.row_bearing_deg()) as stack:
        stack.start_sitl("--spawn", f"{north},{east},{down}", "--spawn-yaw-deg", str(yaw_deg), "--end-after-disarm",
                         "1", "--max-sim-time", "300", "--truth-log", str(run_dir / "truth.bin"))
        gcs = FleetGcs(stack.ports.gcs_remote)
        for i in range(3):
            stack.start_autopilot("--lockstep-wait-client", "60", index=i)
        for i in range(3):
            stack.start_guidance("--follower", "nlgl", "--path", "line", "--path-set", "start=[0,0,2]",
                                 "--path-set", "length_m=12", "--laps", "1", index=i)
        session = open_session(connect=[stack.ports.zenoh_endpoint])
        status: dict[str, dict] = {n: {} for n in stack.names}
        subs = [session.declare_subscriber(guidance_status_key(n), lambda s, n=n: status[n].update(
            json.loads(s.payload.to_bytes()))) for n in stack.names]
        deadline = time.monotonic() + 240
        while not all(s.get("phase") == "follow" and s.get("gamma", 0) > 1.0 for s in status.values()):
            assert time.monotonic() < deadline, f"not all on the path: {status}"
            assert all(p.running() for p in stack.processes.values()), stack.casualty().tail()
            gcs.pump(0.1)
        for sub in subs:
            sub.undeclare()
        session.close()
        assert sorted(gcs.heartbeats) == [1, 2, 3]  # one station on the shared port sees every vehicle
        assert all(gcs.mode(s) == FlightMode.OFFBOARD for s in (1, 2, 3))
        victim = stack.processes["guidance_quad1"]
        victim.popen.kill()  # no goodbye: quad1's offboard client just dies
        victim.wait(5)
        landed = gcs.wait_sim(lambda g: not g.armed(2), sim_s=line["length_m"] / 0.45, speed=0.3)
        assert landed, f"quad1 still armed: {gcs.said}"
        # at quad1's disarm the others are still armed, following, in OFFBOARD
        assert gcs.armed(1) and gcs.armed(3) and gcs.mode(1) == gcs.mode(3) == FlightMode.OFFBOARD
        assert any("offboard lost" in t for t in gcs.said.get(2, []))
        assert not any("offboard lost" in t for s in (1, 3) for t in gcs.said.get(s, []))
        assert stack.processes["guidance_quad0"].running() and stack.processes["guidance_quad2"].running()
    quad1 = TruthLog.read(run_dir / "truth_quad1.bin")
    assert -quad1["down"].min() > 1.5 and quad1["armed"][-1] == 0.0 and quad1["on_ground"][-1] == 1.0


def test_fleet_misuse_is_refused_before_anything_starts(capsys):
    assert quadpath(["fly", "--vehicles", "2", "--spacing", "0.5"]) == 2
    assert "at least 0.9446 m" in capsys.readouterr().err  # two arm lengths of the Table 5 vehicle (0.2223 m) + 0.5 m
    assert quadpath(["fly", "--vehicles", "2", "--vehicle-names", "a,a"]) == 2
    assert "must differ" in capsys.readouterr().err
    assert quadpath(["fly", "--vehicles", "2", "--record"]) == 2
    assert quadpath(["up", "--vehicles", "0"]) == 2
    assert "1..254" in capsys.readouterr().err
