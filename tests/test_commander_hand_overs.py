"""The commander's hand-overs within one tick (a mission to AUTO.LAND / AUTO.RTL, an RTL arriving
over home to AUTO.LAND): the demand of that tick is the new mode's, computed once."""

from __future__ import annotations

import pytest

from autopilot.cascade import CascadeTarget, Horizontal
from autopilot.commander import Commander, DemandKind
from autopilot.estimator import Estimate
from autopilot.mission import MissionItem, MissionRunner
from autopilot.params import ParamStore, flight_params, load_gains
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from quadpath_interfaces.records import VehicleState

DT = 0.004
NAN = float("nan")


def estimate(t: float, x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Estimate:
    state = VehicleState(t, x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return Estimate(state, 0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -9.81))


def flying(**params) -> tuple[Commander, list[int]]:
    """A commander armed and airborne at 5 m over home, in Hold, with an (empty) mission."""
    store = ParamStore(load_gains() + flight_params(50.0, 1))
    for name, value in params.items():
        assert store.set(name, value)[0]
    commander = Commander(store, lambda severity, text: None)
    reached: list[int] = []
    commander.mission = MissionRunner(store, Home(), reached.append)
    assert commander.arm(0.0, estimate(0.0)) == M.MAV_RESULT_ACCEPTED
    commander.update(DT, estimate(DT, z=5.0), DT)  # lift-off detected
    assert not commander.landed
    return commander, reached


def item(command: int, frame: int = M.MAV_FRAME_LOCAL_NED, x: int = 0, y: int = 0, z: float = -5.0) -> MissionItem:
    return MissionItem(0, frame, command, 0, 1, NAN, NAN, NAN, NAN, x, y, z)


def test_rtl_over_home_hands_over_to_land_starting_where_the_vehicle_is():
    commander, _ = flying(RTL_RETURN_ALT=3.0)
    assert commander.set_mode(FlightMode.RTL, 0.1, estimate(0.1, x=10.0, z=5.0)) == M.MAV_RESULT_ACCEPTED
    climb = commander.update(0.1, estimate(0.1, x=10.0, z=5.0), DT)  # high enough already: return
    assert climb.target == CascadeTarget(Horizontal.POSITION, 0.0, 0.0, 5.0, 0.0)
    demand = commander.update(0.2, estimate(0.2, x=0.1, z=5.0), DT)
    assert commander.mode == FlightMode.LAND
    assert demand.kind == DemandKind.CASCADE
    assert demand.target == CascadeTarget(Horizontal.POSITION, 0.0, 0.0, 5.0, 0.0)  # over home, no step yet


def test_a_mission_land_item_hands_over_to_land_over_its_position():
    commander, reached = flying()
    commander.mission.replace([item(M.MAV_CMD_NAV_LAND, x=1000)])  # 0.1 m north, local NED
    assert commander.set_mode(FlightMode.MISSION, 0.1, estimate(0.1, z=5.0)) == M.MAV_RESULT_ACCEPTED
    demand = commander.update(0.1, estimate(0.1, z=5.0), DT)
    assert commander.mode == FlightMode.LAND and reached == [0]
    assert demand.target == CascadeTarget(Horizontal.POSITION, 0.1, 0.0, pytest.approx(5.0 - 0.7 * DT), 0.0)


def test_a_mission_rtl_item_hands_over_to_rtl_which_may_turn_home_in_the_same_tick():
    commander, reached = flying(RTL_RETURN_ALT=3.0)
    commander.mission.replace([item(M.MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=M.MAV_FRAME_MISSION, z=0.0)])
    assert commander.set_mode(FlightMode.MISSION, 0.1, estimate(0.1, x=4.0, z=5.0)) == M.MAV_RESULT_ACCEPTED
    demand = commander.update(0.1, estimate(0.1, x=4.0, z=5.0), DT)
    assert commander.mode == FlightMode.RTL and reached == [0]
    assert demand.target == CascadeTarget(Horizontal.POSITION, 0.0, 0.0, 5.0, 0.0)  # climb done: return


def test_a_finished_mission_holds_where_it_ended():
    commander, _ = flying()
    commander.mission.replace([item(M.MAV_CMD_NAV_WAYPOINT, z=-5.0)])  # at home, 5 m up: reached at once
    assert commander.set_mode(FlightMode.MISSION, 0.1, estimate(0.1, z=5.0)) == M.MAV_RESULT_ACCEPTED
    demand = commander.update(0.1, estimate(0.1, x=0.05, z=5.0), DT)  # reached, no hold time: done
    assert commander.mode == FlightMode.LOITER
    assert demand.target == CascadeTarget(Horizontal.POSITION, 0.05, 0.0, 5.0, 0.0)
