"""The flight plan's two starts and two finishes (guidance.flight_plan.PathFlight): from the ground or
from a hover at the path's start, landing or hovering at its end, driven sample by sample with a
stand-in for the autopilot's side of the link."""

from __future__ import annotations

import pytest

from guidance.flight_plan import FINISH_HOVER, START_HOVER, PathFlight, Phase
from guidance.followers.carrot import CarrotChasing as Carrot
from guidance.offboard import OffboardLink, VehicleStatus
from guidance.paths.helix import Helix
from quadpath_interfaces.mavlink import FORCE_ARM_MAGIC, mavlink
from quadpath_interfaces.px4 import MainMode
from quadpath_interfaces.records import PositionYaw, VehicleState

M = mavlink
DT = 0.02  # the follower's 50 Hz


class AutopilotSide:
    """What the plan reads of the link (status, acks) and how it builds commands: a real OffboardLink's
    message builders, no socket.  ``accept`` answers every command sent so far with ACCEPTED, as the
    autopilot's COMMAND_ACK would before the next sample."""

    def __init__(self):
        self.status = VehicleStatus(connected=True)
        self.target = (1, 1)

    command_message = OffboardLink.command_message
    param_set_message = OffboardLink.param_set_message

    def accept(self, messages: list) -> None:
        for msg in messages:
            if msg.get_type() == "COMMAND_LONG":
                self.status.acks[msg.command] = M.MAV_RESULT_ACCEPTED
                if msg.command == M.MAV_CMD_COMPONENT_ARM_DISARM:
                    self.status.armed = msg.param1 == 1


def hovering_at(path, t: float) -> VehicleState:
    x, y, z = path.point(path.gamma_start)
    return VehicleState(t, x, y, z, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, path.heading(path.gamma_start))


def commands(messages: list) -> list:
    return [(m.command, m.param1, m.param2, m.param3) for m in messages if m.get_type() == "COMMAND_LONG"]


def test_a_hover_start_arms_in_the_air_at_the_first_sample_then_offboard_then_follows():
    course = Helix().for_laps(1)
    link = AutopilotSide()
    flight = PathFlight(link, Carrot(course, {}), laps=1, start=START_HOVER)

    first = flight.step(hovering_at(course, 0.0))
    # PX4 refuses to arm a vehicle that is not landed unless forced (param2 21196): forced, at once,
    # with the hold at the path's start closing the batch so the autopilot holds from its first tick
    assert commands(first.messages) == [(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, float(FORCE_ARM_MAGIC), 0.0)]
    assert first.setpoint == PositionYaw(*course.point(course.gamma_start), course.heading(course.gamma_start))
    assert flight.phase == Phase.ARM and not first.last
    assert not any(m.get_type() == "PARAM_SET" for m in first.messages)  # no MIS_TAKEOFF_ALT: no take-off
    link.accept(first.messages)

    second = flight.step(hovering_at(course, DT))
    assert flight.phase == Phase.OFFBOARD
    assert commands(second.messages) == [(M.MAV_CMD_DO_SET_MODE,
                                          float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_SAFETY_ARMED),
                                          float(MainMode.OFFBOARD), 0.0)]
    link.accept(second.messages)

    third = flight.step(hovering_at(course, 2 * DT))
    assert flight.phase == Phase.FOLLOW
    assert not isinstance(third.setpoint, PositionYaw)  # the follower's own output from this sample on
    assert set(flight.log.events) == {"prepare", "arm", "offboard", "follow"}  # no take-off, no settle
    assert flight.log.events["follow"] == pytest.approx(2 * DT)


def test_a_ground_start_sets_the_take_off_altitude_and_arms_unforced():
    course = Helix().for_laps(1)
    link = AutopilotSide()
    flight = PathFlight(link, Carrot(course, {}), laps=1)
    ground = hovering_at(course, 0.0)._replace(z=0.0)
    first = flight.step(ground)
    assert [m.get_type() for m in first.messages] == ["PARAM_SET"]
    assert first.messages[0].param_id == "MIS_TAKEOFF_ALT" and first.messages[0].param_value == pytest.approx(3.0)
    link.status.params["MIS_TAKEOFF_ALT"] = 3.0
    flight.step(ground._replace(t=DT))
    second = flight.step(ground._replace(t=2 * DT))
    assert commands(second.messages) == [(M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0, 0.0)]  # not forced
    link.accept(second.messages)
    flight.step(ground._replace(t=3 * DT))
    assert flight.phase == Phase.TAKEOFF
    fourth = flight.step(ground._replace(t=4 * DT))  # each command goes in the answer after its phase began
    assert commands(fourth.messages)[0][0] == M.MAV_CMD_NAV_TAKEOFF


def fly_to_the_end(finish: str) -> tuple[PathFlight, list]:
    """A hover start on a sliver of the helix (0.002 laps, 3.8 cm of arc), the vehicle moving along it."""
    course = Helix().for_laps(0.002)
    link = AutopilotSide()
    flight = PathFlight(link, Carrot(course, {}), laps=0.002, start=START_HOVER, finish=finish)
    answers = []
    for k in range(40):
        x, y, z = course.point(course.gamma_start + k * 0.0005)
        answers.append(flight.step(hovering_at(course, k * DT)._replace(x=x, y=y, z=z)))
        link.accept(answers[-1].messages)
        if flight.phase not in (Phase.ARM, Phase.OFFBOARD, Phase.FOLLOW):
            break
    return flight, answers


def test_a_hover_finish_ends_the_flight_at_the_sample_that_completes_the_laps():
    flight, answers = fly_to_the_end(FINISH_HOVER)
    assert flight.phase == Phase.DONE and flight.failure is None
    last = answers[-1]
    assert last.last and not isinstance(last.setpoint, PositionYaw)  # the follower's own, leaving lockstep ...
    assert last.run_over  # ... saying the flight is over (CMD_LOCKSTEP_CLIENT 0, param4 1)
    assert not any(c[0] == M.MAV_CMD_NAV_LAND for a in answers for c in commands(a.messages))
    assert flight.follower.gamma >= flight.stop_gamma
    assert flight.log.events["done"] == pytest.approx((len(answers) - 1) * DT)
    assert "land" not in flight.log.events


def test_a_landing_finish_commands_the_landing_at_that_sample():
    flight, answers = fly_to_the_end("land")
    assert flight.phase == Phase.LAND and not answers[-1].last and not answers[-1].run_over
    assert any(c[0] == M.MAV_CMD_NAV_LAND for c in commands(answers[-1].messages))


def test_an_unknown_start_is_refused():
    course = Helix().for_laps(1)
    with pytest.raises(ValueError, match="ground, hover"):
        PathFlight(AutopilotSide(), Carrot(course, {}), laps=1, start="air")
    with pytest.raises(ValueError, match="land, hover"):
        PathFlight(AutopilotSide(), Carrot(course, {}), laps=1, finish="crash")


@pytest.mark.parametrize(("argv", "why"), [
    (["--start", "hover", "--estimator", "ekf", "--sensors", "px4-sitl"], "EKF needs the ground start"),
    (["--start", "hover", "--path", "mission", "--mission", "{mission}"], "a mission takes off from home"),
    (["--start", "hover", "--path", "line", "--path-set", "start=[0, 0, 0]"], "a hover start needs it above"),
])
def test_quadpath_fly_refuses_a_hover_start_it_cannot_fly_before_anything_starts(argv, why, tmp_path, capsys):
    from tools.cli import main

    mission = tmp_path / "mission.txt"
    mission.write_text("0 0 -3\n3 0 -3\n")
    run = tmp_path / "run"
    assert main(["fly", *[a.replace("{mission}", str(mission)) for a in argv], "--out", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert why in err and "\n" not in err
    assert not run.exists()  # no run folder, no process


def test_the_flight_config_spawns_a_hover_start_at_the_path_start_facing_along_it():
    from tools.flight import FlightConfig

    ground = FlightConfig(path="helix", laps=1)
    hover = FlightConfig(path="helix", laps=1, start=START_HOVER)
    (position, yaw_deg), (hover_position, hover_yaw_deg) = ground.spawn(), hover.spawn()
    assert position == (3.0, 0.0, 0.0) and hover_position == (3.0, 0.0, -3.0)  # NED: 3 m up at (3, 0)
    assert yaw_deg == hover_yaw_deg == pytest.approx(-90.0)  # the helix starts heading west (paper +y)
