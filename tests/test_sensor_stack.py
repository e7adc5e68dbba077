"""Sensor profiles in the running programs: the simulator under ``--sensors px4-sitl`` (fed by a
minimal lockstep autopilot of this test) sends GPS at its rate, drops and restores it on the zenoh
``gps`` op and names the profile in its truth log; and a short flight on noisy sensors with the
autopilot's truth estimator."""

from __future__ import annotations

import time

import pytest

from quadpath_interfaces.bus import open_session, query_json, sim_key
from quadpath_interfaces.mavlink import LOOPBACK, UdpEndpoint, mavlink
from quadpath_interfaces.truth import TruthLog
from tools.flight import FlightConfig, fly
from tools.launch import Stack

pytestmark = pytest.mark.integration

WALL_LIMIT_S = 60.0  # bound of every wall wait; the simulated intervals below take well under a second
PX4_GPS_DELAY_STEPS = 30  # px4-sitl's 120 ms: a fix stamped t arrives with the HIL step at t + 120 ms


class LockstepAutopilot:
    """Answers each HIL_SENSOR with idle actuators (the vehicle stays on the ground) and notes the HIL
    steps HIL_GPS fixes came with (from their stamps, so a resent step counts once)."""

    def __init__(self, sim_port: int):
        self.link = UdpEndpoint(None, (LOOPBACK, sim_port), system_id=1, component_id=1, name="test-ap")
        self.fixes: set[int] = set()
        self.step = -1
        self.pending = None  # the HIL_SENSOR not answered yet

    @property
    def gps_steps(self) -> list[int]:
        return sorted(t // 4000 + PX4_GPS_DELAY_STEPS for t in self.fixes)

    def heartbeat(self) -> None:
        self.link.send(mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3))

    def next_sensor(self):
        """Read until the next HIL_SENSOR (not yet answered)."""
        deadline = time.monotonic() + WALL_LIMIT_S
        beat = 0.0
        while time.monotonic() < deadline:
            if self.step < 0 and time.monotonic() - beat > 0.25:  # until the simulator (starting up) hears us
                self.heartbeat()
                beat = time.monotonic()
            for msg in self.link.receive():
                kind = msg.get_type()
                if kind == "HIL_GPS":
                    self.fixes.add(msg.time_usec)
                elif kind == "HIL_SENSOR" and msg.time_usec // 4000 > self.step:
                    self.step = msg.time_usec // 4000
                    self.pending = msg
                    return msg
            time.sleep(0.0005)
        raise TimeoutError("no HIL_SENSOR from the simulator")

    def answer(self) -> None:
        msg, self.pending = self.pending, None
        self.link.send(mavlink.MAVLink_hil_actuator_controls_message(msg.time_usec, [0.0] * 16, 0, 1))

    def run_to(self, step: int) -> None:
        while self.step < step:
            self.next_sensor()
            if self.step < step:
                self.answer()


def wait_for_control_plane(session, vehicle: str) -> None:
    """Until the new session has a route to the simulator's queryables (a query before that finds nobody)."""
    deadline = time.monotonic() + WALL_LIMIT_S
    while True:
        try:
            query_json(session, sim_key(vehicle, "status"), timeout_s=2.0)
            return
        except TimeoutError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def test_the_gps_op_drops_and_restores_hil_gps(run_dir):
    truth_path = run_dir / "truth.bin"
    with Stack(run_dir) as stack:
        stack.start_sitl("--sensors", "px4-sitl", "--seed", "4", "--truth-log", str(truth_path))
        session = open_session(connect=[stack.ports.zenoh_endpoint])
        ap = LockstepAutopilot(stack.ports.sim)
        try:
            wait_for_control_plane(session, stack.vehicle)
            ap.run_to(600)  # on the step's HIL_SENSOR, not answered: the simulator waits at step 600
            on = [s for s in ap.gps_steps if 100 <= s < 600]
            assert on == list(range(100, 600, 50))  # 5 Hz, from step 50 (the 120 ms delay) on
            answer = query_json(session, sim_key(stack.vehicle, "gps"), {"available": False}, timeout_s=10.0)
            assert answer["ok"] and answer["gps_available"] is False and answer["sensors"] == "px4-sitl"
            ap.answer()
            ap.run_to(1100)
            assert [s for s in ap.gps_steps if s > 600] == []  # dropped from the very next step
            assert query_json(session, sim_key(stack.vehicle, "gps"), {"available": True}, timeout_s=10.0)["ok"]
            ap.answer()
            ap.run_to(1600)
            assert [s for s in ap.gps_steps if s > 1100] == list(range(1150, 1601, 50))
            bad = query_json(session, sim_key(stack.vehicle, "gps"), {"available": "no"}, timeout_s=10.0)
            assert not bad["ok"] and "available" in bad["error"]
            ap.answer()
        finally:
            session.close()
            ap.link.sock.close()
    header = TruthLog.read(truth_path).header["sensors"]
    assert (header["name"], header["seed"], header["gps"]["delay_s"]) == ("px4-sitl", 4, 0.12)


def test_ground_truth_flies_noisy_sensors_as_it_flies_ideal_ones(run_dir):
    """The truth estimator flies on ground-truth ODOMETRY, and with an accelerometer that is not exact
    the launcher has it take the velocity loops' D signal from the simulator's truth too (QP_EST_ACC 1:
    HIL_STATE_QUATERNION every step).  From HIL_SENSOR, px4-sitl's turn-on bias b would shift the hold
    by QP_VEL_KD/(QP_VEL_KP·QP_POS_KP)·b (0.31 s²·b: ~6 cm at its σ), beyond the guidance's 5 cm
    settle tolerance: seed 1 failed "did not settle".  Now the noisy flight is the ideal one but for
    HIL_STATE_QUATERNION's 1 mG resolution."""
    noisy = fly(FlightConfig(follower="nlgl", path="helix", laps=0.2, start="hover", finish="hover",
                            sensors="px4-sitl", seed=1),
                run_dir / "noisy")
    assert noisy["completed"], noisy.get("failure")
    sensors = noisy["sensors"]
    assert (sensors["name"], sensors["seed"]) == ("px4-sitl", 1)
    assert sensors["accelerometer"]["turn_on_bias_sigma"] == 0.196
    ideal = fly(FlightConfig(follower="nlgl", path="helix", laps=0.2, start="hover", finish="hover", seed=1),
                run_dir / "ideal")
    assert noisy["laps"][0]["mean_distance_m"] == pytest.approx(ideal["laps"][0]["mean_distance_m"], abs=1e-3)
    assert noisy["laps"][0]["lap_time_s"] == pytest.approx(ideal["laps"][0]["lap_time_s"], abs=0.05)
