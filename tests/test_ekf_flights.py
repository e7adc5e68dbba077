"""The EKF in the flying stack (QP_EST 1): a short lockstep flight whose metrics carry the estimation
error, and the GPS-loss failsafe end to end (HIL_GPS stopped through the simulator's zenoh ``gps``
op while hovering: "GPS lost", dead reckoning, "Navigation failure", a landing and a disarm), on a
real-time ×5 stack with a pymavlink ground station; every wait bounded in simulated time."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from quadpath_interfaces.bus import open_session, query_json, sim_key
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from quadpath_interfaces.truth import TruthLog
from tests.mavlink_gcs import Gcs, gcs_statustexts
from tools.flight import FlightConfig, fly
from tools.launch import Stack

pytestmark = pytest.mark.integration

AHRS = M.MAV_SYS_STATUS_AHRS
POSITION_FLAGS = M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_POS_HORIZ_ABS | M.ESTIMATOR_POS_VERT_ABS
NOAID_S = 2.0  # EKF2_NOAID_TOUT for the test (PX4's 5 s): dead reckoning this long, then invalid


def test_a_helix_flown_on_the_ekf_reports_its_estimation_error(run_dir):
    m = fly(FlightConfig(follower="nlgl", laps=0.25, estimator="ekf"), run_dir)
    assert m["completed"], m.get("failure")
    assert m["estimator"] == "ekf"
    # ideal sensors: the filter's error is GPS quantisation (1e-7° ≈ 1.1 cm); the launcher sets
    # EKF2_GPS_DELAY to the profile's 0 ms (measured: 6 mm RMS, NLGL 0.044 m over a whole lap)
    assert 0.0 < m["estimation_position_rms_m"] < 0.03
    assert 0.0 < m["estimation_yaw_rms_deg"] < 0.5
    assert m["mean_distance_m"] < 0.15  # a quarter lap from the start: NLGL's capture transient included


@contextlib.contextmanager
def ekf_stack(run_dir, *autopilot_args: str):
    """sitl (real time ×5, truth log) + autopilot on its EKF (GCS tlog), a Gcs, and the sim ops."""
    with Stack(run_dir) as stack:
        stack.start_sitl("--realtime", "--speed", "5", "--truth-log", str(run_dir / "truth.bin"))
        stack.start_autopilot("--tlog", str(run_dir / "gcs.tlog"), "--param", "QP_EST=1", *autopilot_args)
        gcs = Gcs(stack.ports.gcs_remote)
        session = open_session(connect=[stack.ports.zenoh_endpoint])
        try:
            gcs.connect()
            yield gcs, lambda op, payload=None: query_json(session, sim_key(stack.vehicle, op), payload,
                                                           timeout_s=10.0)
        finally:
            session.close()
            gcs.close()
    assert "Traceback" not in (run_dir / "autopilot.log").read_text()


def test_gps_loss_dead_reckons_then_lands_and_disarms(run_dir):
    with ekf_stack(run_dir, "--param", f"EKF2_NOAID_TOUT={NOAID_S * 1e6:.0f}", "--param",
                   "MPC_LAND_SPEED=1.5") as (gcs, sim):
        assert gcs.result(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 200_000) \
            == M.MAV_RESULT_ACCEPTED
        ready = gcs.wait_message("SYS_STATUS", lambda m: m.onboard_control_sensors_health & AHRS
                                 and m.onboard_control_sensors_health & 0x10000000, wall_s=20.0)
        assert ready is not None and ready.onboard_control_sensors_present & AHRS, "the EKF never converged"
        status = gcs.wait_message("ESTIMATOR_STATUS", lambda m: m.flags & POSITION_FLAGS == POSITION_FLAGS)
        assert status is not None and status.pos_horiz_accuracy < 1.0
        gcs.take_off()
        aided = gcs.wait_message("ESTIMATOR_STATUS")
        assert sim("gps", {"available": False})["gps_available"] is False
        assert gcs.wait_sim(lambda g: any(t.startswith("GPS lost") for t in g.texts), 2.0), gcs.texts
        # dead reckoning: still a position, less and less accurate, until EKF2_NOAID_TOUT
        dead = gcs.wait_message("ESTIMATOR_STATUS", lambda m: m.pos_horiz_accuracy > 2 * aided.pos_horiz_accuracy
                                and m.flags & M.ESTIMATOR_POS_HORIZ_ABS)
        assert dead is not None, "the position accuracy did not degrade"
        assert gcs.custom_mode == FlightMode.LOITER  # no action before the position is invalid
        assert gcs.wait_sim(lambda g: any(t.startswith("Navigation failure") for t in g.texts), NOAID_S + 2.0), \
            gcs.texts
        assert gcs.wait_sim(lambda g: g.custom_mode == FlightMode.LAND, 1.0), gcs.custom_mode
        lost = gcs.wait_message("ESTIMATOR_STATUS", lambda m: not m.flags & M.ESTIMATOR_POS_HORIZ_ABS)
        assert lost is not None and lost.flags & M.ESTIMATOR_POS_VERT_ABS  # the baro still holds the height

        def down(g) -> bool:
            state = g.last.get("EXTENDED_SYS_STATE")
            return not g.armed and state is not None and state.landed_state == M.MAV_LANDED_STATE_ON_GROUND

        assert gcs.wait_sim(down, 15.0), (gcs.height, gcs.texts)
    truth = TruthLog.read(run_dir / "truth.bin")
    assert -truth["down"].min() > 2.0, "it never flew"
    assert truth["armed"][-1] == 0.0 and truth["on_ground"][-1] == 1.0
    # it landed where it hovered: dead reckoning on an ideal IMU drifts little
    assert np.hypot(truth["north"][-1], truth["east"][-1]) < 0.5
    said = gcs_statustexts(run_dir / "gcs.tlog")
    for text in ("GPS lost", "Navigation failure: position lost, landing", "Landing detected"):
        assert any(t.startswith(text) for t in said), (text, said)


def test_noisy_sensors_the_ekf_and_turbulence_fly_the_same_flight_from_the_same_seed(tmp_path):
    """Every random stream (IMU, mag, baro, GPS, Dryden) is seeded from the run's seed and the EKF is
    arithmetic on what it receives: the same seed gives the same ground truth byte for byte, another
    seed another flight."""
    def flight(name: str, seed: int, max_sim_time_s: float | None = None) -> bytes:
        cfg = FlightConfig(follower="nlgl", laps=0.05, finish="hover", sensors="px4-sitl", estimator="ekf",
                           wind="dryden:3", seed=seed, max_sim_time_s=max_sim_time_s)
        fly(cfg, tmp_path / name)
        return (tmp_path / name / "truth.bin").read_bytes()

    # another seed differs from the first rows on (its noise, its gusts): 15 simulated s show it
    first, again, other = flight("a", 5), flight("b", 5), flight("c", 6, max_sim_time_s=15.0)
    assert len(first) > 10_000 and first == again and other != first
    rows = {name: TruthLog.read(tmp_path / name / "truth.bin") for name in ("a", "c")}
    n = min(len(rows["a"]), len(rows["c"]))
    assert not np.array_equal(rows["a"].data[:n, 1:4], rows["c"].data[:n, 1:4])  # another seed, another path
