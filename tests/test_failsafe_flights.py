"""Each failsafe flown end to end on a real-time stack (sitl + autopilot ×5) with a pymavlink ground
station, in simulated time: data-link loss (PX4's arming gate, then a landing that a regained link
does not undo), the battery (return at critical, land at emergency, no arming after), and the
geofence (a hold at the breach, then a landing at a second breach).  Each ends landed and disarmed,
with a complete truth log and the events in the GCS link's tlog.  Small parameter values and an
initial charge just above a threshold keep each flight to seconds."""

from __future__ import annotations

import contextlib
import math
import struct
import time

import numpy as np
import pytest

from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from quadpath_interfaces.truth import TruthLog
from tests.mavlink_gcs import NAN, SPEED, Gcs, gcs_statustexts
from tools.launch import Stack

pytestmark = pytest.mark.integration

ARM, TAKEOFF, LAND, REPOSITION = (M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
                                  M.MAV_CMD_DO_REPOSITION)
ACCEPTED, DENIED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED
HEARTBEAT_EVERY_S = 0.1  # wall s: 0.5 simulated s at ×5, well inside any COM_DL_LOSS_T used here
HIL_STEP_S = 0.004


class PilotGcs(Gcs):
    """A ground station whose HEARTBEATs (``heartbeat_type``) go out on wall time while ``beating``."""

    def __init__(self, port: int, heartbeat_type: int = M.MAV_TYPE_GCS):
        super().__init__(port)
        self.heartbeat_type = heartbeat_type
        self.beating = False
        self._next_beat = 0.0

    def heartbeat(self) -> None:
        self.mav.heartbeat_send(self.heartbeat_type, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)

    def recv(self, timeout: float = 0.1):
        now = time.monotonic()
        if self.beating and now >= self._next_beat:
            self.heartbeat()
            self._next_beat = now + HEARTBEAT_EVERY_S
        return super().recv(min(timeout, HEARTBEAT_EVERY_S / 2))

    @property
    def speed(self) -> float:
        lp = self.last["LOCAL_POSITION_NED"]
        return math.sqrt(lp.vx**2 + lp.vy**2 + lp.vz**2)

    def said(self, text: str) -> bool:
        return any(t.startswith(text) for t in self.texts)

    def wait_text(self, text: str, sim_s: float) -> None:
        assert self.wait_sim(lambda g: g.said(text), sim_s), f"no {text!r} within {sim_s} s: {self.texts}"

    def wait_landed_and_disarmed(self, sim_s: float) -> None:
        def down(g) -> bool:
            state = g.last.get("EXTENDED_SYS_STATE")
            return not g.armed and state is not None and state.landed_state == M.MAV_LANDED_STATE_ON_GROUND

        assert self.wait_sim(down, sim_s), f"not landed and disarmed: {self.height:.2f} m, {self.texts}"


@contextlib.contextmanager
def failsafe_stack(run_dir, *autopilot_args: str, heartbeat_type: int = M.MAV_TYPE_GCS):
    """sitl (real time ×SPEED, truth log) + autopilot (GCS tlog), and a PilotGcs connected to it."""
    with Stack(run_dir) as stack:
        stack.start_sitl("--realtime", "--speed", str(SPEED), "--truth-log", str(run_dir / "truth.bin"))
        stack.start_autopilot("--tlog", str(run_dir / "gcs.tlog"), *autopilot_args)
        gcs = PilotGcs(stack.ports.gcs_remote, heartbeat_type)
        try:
            gcs.connect()
            yield stack, gcs
        finally:
            gcs.close()
    assert "Traceback" not in (run_dir / "autopilot.log").read_text()


def check_flight_record(run_dir, *texts: str) -> TruthLog:
    """After the stack stopped: every HIL step in the truth log, from t = 0 to a landed and disarmed
    end, having flown; and each failsafe text in the GCS tlog."""
    truth = TruthLog.read(run_dir / "truth.bin")
    steps = np.diff(truth["t"])
    assert truth["t"][0] == 0.0 and np.allclose(steps, HIL_STEP_S), "the truth log has gaps"
    assert -truth["down"].min() > 1.0, "it never flew"
    assert truth["armed"][-1] == 0.0 and truth["on_ground"][-1] == 1.0
    said = gcs_statustexts(run_dir / "gcs.tlog")
    for text in texts:
        assert any(t.startswith(text) for t in said), (text, said)
    return truth


def test_data_link_loss_lands_and_a_regained_link_does_not_undo_it(run_dir):
    with failsafe_stack(run_dir, "--param", "NAV_DLL_ACT=3", "--param", "COM_DL_LOSS_T=5",
                        heartbeat_type=M.MAV_TYPE_ONBOARD_CONTROLLER) as (stack, gcs):
        gcs.beating = True  # as a companion computer: not a ground station for PX4
        gcs.sleep_sim(1.0)
        assert gcs.result(ARM, 1) == DENIED
        gcs.wait_text("Preflight Fail: No connection to the GCS", 2.0)
        gcs.heartbeat_type = M.MAV_TYPE_GCS
        gcs.sleep_sim(1.0)
        gcs.take_off()
        gcs.beating = False
        gcs.wait_text("Connection to ground station lost", 5.0 + 3.0)
        assert gcs.wait_sim(lambda g: g.custom_mode == FlightMode.LAND, 1.0), gcs.custom_mode
        assert gcs.wait_sim(lambda g: g.heartbeat_msg.system_status == M.MAV_STATE_CRITICAL, 2.0)
        gcs.beating = True
        gcs.wait_text("GCS connection regained", 2.0)
        assert gcs.custom_mode == FlightMode.LAND and gcs.height > 0.5  # still coming down: not undone
        gcs.wait_landed_and_disarmed(15.0)
    check_flight_record(run_dir, "Connection to ground station lost", "GCS connection regained")


def test_battery_returns_at_critical_lands_at_emergency_and_refuses_to_arm(run_dir):
    # critical at 7 %, emergency at 6.6 %: about 6 simulated s of hover apart, while the return climbs
    with failsafe_stack(run_dir, "--battery-charge", "0.072", "--param", "COM_LOW_BAT_ACT=3",
                        "--param", "BAT_EMERGEN_THR=0.066", "--param", "RTL_RETURN_ALT=8",
                        "--param", "MPC_LAND_SPEED=1.5") as (stack, gcs):
        assert gcs.result(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_BATTERY_STATUS, 200_000) == ACCEPTED
        gcs.recording = {"BATTERY_STATUS"}
        low = gcs.wait_message("BATTERY_STATUS", lambda m: m.charge_state == M.MAV_BATTERY_CHARGE_STATE_LOW)
        assert low is not None and low.battery_remaining == 7
        assert gcs.said("Low battery level, return advised")
        assert gcs.result(ARM, 1) == ACCEPTED and gcs.result(TAKEOFF) == ACCEPTED
        gcs.wait_text("Critical battery level, returning", 10.0)
        assert gcs.wait_sim(lambda g: g.custom_mode == FlightMode.RTL, 1.0), gcs.custom_mode
        gcs.wait_text("Emergency battery level, landing", 15.0)
        assert gcs.wait_sim(lambda g: g.custom_mode == FlightMode.LAND, 1.0), gcs.custom_mode
        gcs.wait_landed_and_disarmed(30.0)
        gcs.sleep_sim(1.0)
        states = {m.charge_state for _, m in gcs.log}
        assert {M.MAV_BATTERY_CHARGE_STATE_LOW, M.MAV_BATTERY_CHARGE_STATE_CRITICAL,
                M.MAV_BATTERY_CHARGE_STATE_EMERGENCY} <= states, states
        status = gcs.last["SYS_STATUS"]
        assert status.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_BATTERY
        assert not status.onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_BATTERY
        assert status.battery_remaining <= 6
        assert gcs.result(ARM, 1) == DENIED
        gcs.wait_text("Preflight Fail: battery level critical", 2.0)
    check_flight_record(run_dir, "Low battery level", "Critical battery level, returning",
                        "Emergency battery level, landing")


def test_geofence_holds_at_a_breach_and_lands_at_the_next(run_dir):
    with failsafe_stack(run_dir, "--param", "GF_MAX_HOR_DIST=3", "--param", "GF_MAX_VER_DIST=4",
                        "--param", "MPC_XY_VEL_MAX=1", "--param", "MPC_LAND_SPEED=1.5") as (stack, gcs):
        gcs.take_off()  # GF_ACTION 2 (hold), PX4's default; at MPC_XY_VEL_MAX 1 m/s a short overshoot
        assert gcs.result(REPOSITION, -1, 0, 0, NAN, 5 * 1e4, 0, -2.5, frame=M.MAV_FRAME_LOCAL_NED) == ACCEPTED
        gcs.wait_text("Geofence: 3.", 10.0)  # 3.0 m from home (max 3 m), to the step
        assert gcs.custom_mode == FlightMode.LOITER
        # the Table 3 cascade brakes late: past the breach point, then back to hold where it was
        assert gcs.wait_sim(lambda g: abs(math.hypot(*g.position[:2]) - 3.0) < 0.15 and g.speed < 0.2, 15.0), \
            gcs.position
        for _ in range(4):  # and stays there (the altitude loop swings a little; the hold is horizontal)
            gcs.sleep_sim(0.5)
            assert abs(math.hypot(*gcs.position[:2]) - 3.0) < 0.2, gcs.position
        assert gcs.heartbeat_msg.system_status == M.MAV_STATE_CRITICAL

        # back inside, then out over the top with GF_ACTION 5 (land): a second breach, told again
        assert gcs.result(REPOSITION, -1, 0, 0, NAN, 1 * 1e4, 0, -2.5, frame=M.MAV_FRAME_LOCAL_NED) == ACCEPTED
        assert gcs.wait_sim(lambda g: math.dist(g.position, (1.0, 0.0, -2.5)) < 0.3, 10.0), gcs.position
        land = struct.unpack("<f", struct.pack("<i", 5))[0]  # an INT32 travels byte-wise, as PX4's
        gcs.mav.param_set_send(1, 1, b"GF_ACTION", land, M.MAV_PARAM_TYPE_INT32)
        assert gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "GF_ACTION" and m.param_value == land)
        assert gcs.result(REPOSITION, -1, 0, 0, NAN, 1 * 1e4, 0, -6.0, frame=M.MAV_FRAME_LOCAL_NED) == ACCEPTED
        gcs.wait_text("Geofence: 4.", 10.0)
        assert gcs.wait_sim(lambda g: g.custom_mode == FlightMode.LAND, 1.0), gcs.custom_mode
        gcs.wait_landed_and_disarmed(15.0)
        assert sum(t.startswith("Geofence: ") for t in gcs.texts) == 2  # once per breach
    check_flight_record(run_dir, "Geofence: 3.", "Geofence: 4.")
