"""A user's tests of their own guidance code, written as a user writes them: the ``quadpath_stack``
fixture (quadpath's pytest plugin, entry point ``pytest11``) and ``guidance.api`` — nothing else of
quadpath is imported here, so whatever these need, a user has."""

from __future__ import annotations

import math
import threading

import pytest

from guidance.api import (
    Follower,
    FollowerOutput,
    FollowerStatus,
    LockstepClient,
    Param,
    VelocityAltitudeYaw,
    build_path,
    flip,
    flip_yaw,
    unwrap_near,
)

pytestmark = pytest.mark.integration


class Carrot(Follower):
    """A carrot on a string: face the path point carrot_m of arc past the closest point and fly at it."""

    name = "users-carrot"
    output = FollowerOutput.VELOCITY_ALTITUDE_YAW
    parameters = (Param("carrot_m", 1.0, "arc from the closest point to the carrot", "m", above=0.0),
                  Param("speed_mps", 0.5, "forward speed", "m/s", above=0.0, maximum=3.0))

    def reset(self, state) -> None:
        self._gamma, self._distance = self.path.gamma_start, None

    def update(self, state) -> VelocityAltitudeYaw:
        closest = self.path.progress(state.position, self._gamma)
        self._gamma, self._distance = closest.gamma, closest.distance
        x, y, z = self.path.point(self.path.gamma_after_arc(closest.gamma, self.params["carrot_m"]))
        yaw = unwrap_near(math.atan2(y - state.y, x - state.x), state.psi)
        return VelocityAltitudeYaw(self.params["speed_mps"], 0.0, z, yaw)

    @property
    def gamma(self) -> float:
        return self._gamma

    def status(self) -> FollowerStatus:
        return FollowerStatus(self._gamma, self._distance)


def below_the_start(path) -> dict:
    """The fixture's spawn options that put the vehicle on the ground below the path start, facing along it."""
    x, y, _ = path.point(path.gamma_start)
    north, east, down = flip(x, y, 0.0)
    return {"spawn": (north, east, down), "spawn_yaw_deg": math.degrees(flip_yaw(path.heading(path.gamma_start)))}


def hovering_at_the_start(path) -> dict:
    """The fixture's options that start the vehicle hovering at the path start, facing along it."""
    x, y, z = path.point(path.gamma_start)
    return {**below_the_start(path), "spawn": flip(x, y, z), "airborne": True}


def test_my_follower_flies_the_line(quadpath_stack):
    path = build_path("line", {"length_m": 6.0})
    stack = quadpath_stack(wind="none", seed=0, **below_the_start(path))
    with LockstepClient(stack.api_url) as client:
        record = client.fly(Carrot(path.for_laps(1), {"carrot_m": 1.0}), path, laps=1)
    assert record.failure is None and record.phase == "done"
    assert record.events["takeoff"] < record.events["follow"]
    stack.wait_disarmed(timeout_sim_s=10)
    m = stack.metrics(record)
    assert m["completed"], m["failure"]
    assert m["follower"] == "users-carrot" and m["path"] == "line" and m["lockstep"] is True
    # measured 0.128 and 0.234 m: the carrot sets the altitude of a point 1 m on, so it flies above the climb
    assert m["mean_distance_m"] < 0.2 and m["max_distance_m"] < 0.35
    truth = stack.truth_log()
    assert truth["armed"][-1] == 0.0 and truth["on_ground"][-1] == 1.0
    top = 3.0 + 6.0 * 0.2 / math.sqrt(2.04)  # the line's end, 3.84 m up; the carrot aims 0.14 m higher
    assert top < -truth["down"].min() < top + 0.3  # measured 4.00 m


def test_my_follower_starts_hovering_at_the_path_start(quadpath_stack):
    """The paper's start: no take-off, the follower takes over at the first samples."""
    path = build_path("line", {"length_m": 3.0})
    with pytest.raises(ValueError, match="above the ground"):
        quadpath_stack(airborne=True, **below_the_start(path))
    with pytest.raises(ValueError, match="EKF needs the ground start"):
        quadpath_stack(estimator="ekf", sensors="px4-sitl", **hovering_at_the_start(path))
    stack = quadpath_stack(**hovering_at_the_start(path))
    with LockstepClient(stack.api_url) as client:
        record = client.fly(Carrot(path.for_laps(1), {"carrot_m": 1.0}), path, laps=1, start="hover")
    assert record.failure is None and record.phase == "done"
    assert "takeoff" not in record.events and record.events["follow"] <= 0.04 + 1e-9
    stack.wait_disarmed(timeout_sim_s=20)
    m = stack.metrics(record)
    assert m["completed"], m["failure"]
    assert m["max_distance_m"] < 0.35
    truth = stack.truth_log()
    assert truth["on_ground"][0] == 0.0 and -truth["down"][0] == pytest.approx(3.0)
    assert truth["armed"][-1] == 0.0 and truth["on_ground"][-1] == 1.0


def test_a_step_function_in_the_background_and_sim_time_waits(quadpath_stack):
    path = build_path("line", {"direction": [1.0, 0.0, 0.0], "length_m": 3.0})  # 3 m north, 3 m up
    stack = quadpath_stack(**below_the_start(path))

    def step(state):
        return VelocityAltitudeYaw(0.5, 0.0, 3.0, 0.0)  # forward at 0.5 m/s, 3 m up, nose north

    flown: dict = {}

    def pilot():
        with LockstepClient(stack.api_url) as client:
            flown["record"] = client.fly(step, path, laps=1)

    thread = threading.Thread(target=pilot, name="pilot", daemon=True)
    thread.start()
    stack.wait_armed(timeout_sim_s=10)
    assert stack.wait_altitude(2.9, 3.1, timeout_sim_s=40) == pytest.approx(3.0, abs=0.1)
    stack.wait_mode("OFFBOARD", timeout_sim_s=60)
    stack.wait_mode("AUTO.LAND", timeout_sim_s=30)
    status = stack.wait_disarmed(timeout_sim_s=30)
    assert status["landed_state"] == "ON_GROUND"
    t = stack.sim_time
    assert stack.wait_sim(0.5) >= t + 0.5
    thread.join(timeout=60)
    assert not thread.is_alive() and "record" in flown
    m = stack.metrics(flown["record"])
    assert m["completed"], m["failure"]
    assert m["follower"] == "step" and m["max_distance_m"] < 0.3


def test_a_stack_that_senses_like_a_vehicle(quadpath_stack):
    """px4-sitl's noisy sensors and the autopilot's EKF, as a user asks for them: a ground station
    hears the EKF's ESTIMATOR_STATUS, and the truth log names the profile and the seed of its noise."""
    from pymavlink import mavutil

    with pytest.raises(ValueError, match="estimator must be one of truth, ekf"):
        quadpath_stack(estimator="kalman")  # refused before anything starts
    stack = quadpath_stack(sensors="px4-sitl", estimator="ekf", seed=4, lockstep=False, speed=2.0)
    gcs = mavutil.mavlink_connection(stack.gcs_pymavlink, source_system=255)
    try:
        status = gcs.recv_match(type="ESTIMATOR_STATUS", blocking=True, timeout=30)
    finally:
        gcs.close()
    assert status is not None and status.get_srcSystem() == 1  # only an EKF sends it
    stack.wait_sim(1.0)
    sensors = stack.truth_log().header["sensors"]
    assert (sensors["name"], sensors["seed"]) == ("px4-sitl", 4)


def test_my_follower_flies_on_the_ekf_with_the_stacks_settle(quadpath_stack):
    """On the EKF the hover holds a few cm off (an accelerometer bias reads as tilt), so the calm-air
    5 cm settle is never met: the handle's ``tolerances`` are what ``quadpath fly`` waits for there."""
    path = build_path("line", {"direction": [1.0, 0.0, 0.0], "length_m": 2.0})
    stack = quadpath_stack(sensors="px4-sitl", estimator="ekf", seed=3, **below_the_start(path))
    assert (stack.tolerances.settle_distance_m, stack.tolerances.settle_speed_mps) == (0.2, 0.1)
    with LockstepClient(stack.api_url) as client:
        record = client.fly(Carrot(path.for_laps(1), {"carrot_m": 1.0}), path, laps=1, tolerances=stack.tolerances)
    assert record.failure is None and record.phase == "done"
    m = stack.metrics(record)
    assert m["completed"], m["failure"]
    assert m["mean_distance_m"] < 0.3
