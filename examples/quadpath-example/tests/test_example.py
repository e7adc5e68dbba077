"""The example's own tests, as a plugin author writes them: the path alone (no processes), then one
flight of the follower on the real stack with quadpath's ``quadpath_stack`` fixture (installed with
quadpath: no conftest, no import)."""

from __future__ import annotations

import math

import pytest
from quadpath_example.follower import Pursuit
from quadpath_example.paths import Trefoil

from guidance.api import LockstepClient, flip, flip_yaw


def test_the_trefoil_derivatives_are_those_of_its_points():
    path, h = Trefoil(size_m=2.0, height_m=0.5), 1e-6
    for g in (0.0, 0.7, 2.0, 4.5):
        for d, (lo, hi) in ((path.tangent(g), (path.point(g - h), path.point(g + h))),
                            (path.curvature(g), (path.tangent(g - h), path.tangent(g + h)))):
            assert d == pytest.approx([(b - a) / (2 * h) for a, b in zip(lo, hi)], abs=1e-5)


def test_pursuit_flies_a_lap_of_the_trefoil(quadpath_stack):
    path = Trefoil()
    course = path.for_laps(1)  # what the follower flies: the lap and a short run-out
    x, y, _ = course.point(course.gamma_start)
    north, east, _ = flip(x, y, 0.0)  # the paper frame (z up) to MAVLink's NED
    stack = quadpath_stack(spawn=(north, east, 0.0), spawn_yaw_deg=math.degrees(flip_yaw(course.heading(0.0))))
    with LockstepClient(stack.api_url) as client:
        record = client.fly(Pursuit(course), path, laps=1)
    stack.wait_disarmed(timeout_sim_s=10)
    m = stack.metrics(record)
    assert m["completed"], m["failure"]
    assert m["max_distance_m"] < 0.4 and m["mean_distance_m"] < 0.25  # measured 0.24 and 0.13 m
