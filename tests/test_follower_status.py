"""One status schema for every follower (guidance.api.FollowerStatus): γ, the follower's own distance
to the path, its VTP and yaw reference where it has them, extras — so `quadpath fly`'s progress line
shows the distance for the control-oriented followers too."""

from __future__ import annotations

import math

import pytest

from guidance.api import FollowerStatus, VehicleState
from guidance.paths import Helix
from guidance.registry import FOLLOWER_GROUP, entries, make_follower
from quadpath_interfaces.airframe import load_airframe
from tools.flight import print_progress


@pytest.mark.parametrize("name", sorted(entries(FOLLOWER_GROUP)))
def test_every_follower_reports_its_distance_in_one_schema(name, capsys):
    path = Helix().for_laps(2.0)
    follower = make_follower(name, path, {}, load_airframe())
    x, y, z = path.point(0.05)
    state = VehicleState(0.0, x + 0.03, y - 0.02, z + 0.01, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2)
    follower.reset(state)
    follower.update(state)
    status = follower.status()
    assert isinstance(status, FollowerStatus)
    row = status.to_dict()
    assert {"gamma", "distance_m", "gamma_vtp", "yaw_ref"} <= set(row)
    assert isinstance(row["distance_m"], float) and 0.0 < row["distance_m"] < 0.1, row
    print_progress({"t": 1.0, "phase": "follow", **row})
    assert "d = 0.0" in capsys.readouterr().err  # the progress line shows it
