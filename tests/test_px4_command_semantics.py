"""PX4's reading of out-of-range but finite command arguments (README, *PX4 command semantics*): a
take-off below the minimum altitude is raised to MIS_TAKEOFF_ALT with PX4's warning, so MAVProxy's
``takeoff 3`` (NAV_TAKEOFF param7 = 3 m AMSL, far below home) flies; integer arguments are rounded as
PX4 rounds them; MISSION_START beyond the mission is denied."""

from __future__ import annotations

import pytest

from autopilot.commander import Commander
from autopilot.params import ParamStore, flight_params, load_gains
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from tests.mavlink_gcs import NAN, realtime_stack
from tests.test_commander_hand_overs import estimate

ACCEPTED, DENIED = M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_DENIED
ARM, TAKEOFF = M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF


def armed_commander(z: float = 0.0) -> tuple[Commander, list[str]]:
    said: list[str] = []
    commander = Commander(ParamStore(load_gains() + flight_params(50.0, 1)), lambda _s, text: said.append(text))
    assert commander.arm(0.0, estimate(0.0, z=z)) == ACCEPTED
    return commander, said


@pytest.mark.parametrize(("requested", "vehicle_z", "target", "told"), [
    (None, 0.0, 2.5, "Using minimum takeoff altitude: 2.50 m"),  # all NaN: the minimum, told
    (-485.0, 0.0, 2.5, "Using minimum takeoff altitude: 2.50 m"),  # MAVProxy's `takeoff 3`: raised, warned
    (2.45, 0.0, 2.5, None),  # within 10 cm of the minimum: raised silently
    (6.0, 0.0, 6.0, None),  # above it: as asked
    (4.0, 8.0, 8.0, "Already higher than takeoff altitude"),  # airborne higher: never down
])
def test_takeoff_altitude_is_raised_to_the_minimum_and_never_goes_down(requested, vehicle_z, target, told):
    commander, said = armed_commander(vehicle_z)
    said.clear()
    assert commander.takeoff(0.0, estimate(0.0, z=vehicle_z), requested, None) == ACCEPTED
    assert commander.mode == FlightMode.TAKEOFF and commander._takeoff[2] == pytest.approx(target)
    assert [t for t in said if t != "Mode AUTO.TAKEOFF"] == ([told] if told else [])


@pytest.mark.integration
def test_mavproxys_takeoff_3_flies_to_the_minimum_and_integer_arguments_round_as_px4(run_dir):
    with realtime_stack(run_dir) as (stack, gcs):
        # ARM_DISARM's action is rounded (PX4 lroundf); anything but 0 or 1 is refused with PX4's words
        assert gcs.result(ARM, 2) == DENIED and "Unsupported ARM_DISARM param: 2.000" in gcs.texts
        assert gcs.result(ARM, 0.6) == ACCEPTED and gcs.wait_sim(lambda g: g.armed, 2.0)
        assert gcs.result(ARM, 0.4) == ACCEPTED and gcs.wait_sim(lambda g: not g.armed, 2.0)
        # message ids are rounded too: 147.6 is AUTOPILOT_VERSION (148), 30.6 ATTITUDE_QUATERNION (31)
        assert gcs.result(M.MAV_CMD_REQUEST_MESSAGE, 147.6) == ACCEPTED
        assert gcs.wait_message("AUTOPILOT_VERSION") is not None
        assert gcs.result(M.MAV_CMD_GET_MESSAGE_INTERVAL, 30.6) == ACCEPTED
        assert gcs.wait_message("MESSAGE_INTERVAL").message_id == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
        # MISSION_START from an item the mission does not have
        assert gcs.result(M.MAV_CMD_MISSION_START, 99, NAN) == DENIED
        assert "Mission start denied: no item 99" in gcs.texts

        # MAVProxy's `takeoff 3`: COMMAND_LONG NAV_TAKEOFF, param7 = 3 m AMSL
        assert gcs.result(ARM, 1) == ACCEPTED
        assert gcs.result(TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0) == ACCEPTED
        assert gcs.wait_sim(lambda g: "Using minimum takeoff altitude: 2.50 m" in g.texts, 1.0), gcs.texts
        assert gcs.wait_sim(lambda g: abs(g.height - 2.5) < 0.2 and g.custom_mode == FlightMode.LOITER, 20.0), \
            f"take-off did not reach 2.5 m: {gcs.height:.2f} m, texts {gcs.texts}"
        assert stack.processes["autopilot"].running()
