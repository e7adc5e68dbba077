"""Several vehicles in one world, without starting a process: PX4's multi-instance port layout, the
vehicles' names and system ids, their origins (spawns that never overlap), the per-vehicle files, and
the separation and contact computation on hand-made tracks (sitl.separation, tools.metrics)."""

from __future__ import annotations

import math

import pytest

from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.fleet import (
    DEFAULT_SPACING_M,
    check_spacing,
    origins_ned,
    row_bearing,
    system_id,
    vehicle_file,
    vehicle_home,
    vehicle_names,
    vehicle_ports,
)
from quadpath_interfaces.geodesy import EARTH_RADIUS_M, Home
from quadpath_interfaces.truth import COLUMNS, TruthLogWriter
from sitl.separation import SeparationMonitor
from tools.flight import FlightConfig
from tools.launch import StackPorts
from tools.metrics import separation

ARM = load_airframe().arm_length  # Table 5: 0.2223 m, two touch below 0.4446 m


@pytest.mark.parametrize("i, expected", [
    (0, (4560, 18570, 14550, 14580, 14540)),
    (1, (4561, 18571, 14550, 14581, 14541)),
    (9, (4569, 18579, 14550, 14589, 14549)),
    (10, (4570, 18580, 14550, 14590, 14549)),  # PX4: past 9 the API remote is 14549, never the GCS's 14550
])
def test_vehicle_i_gets_px4s_ports_and_system_id_i_plus_1(i, expected):
    p = vehicle_ports(i)
    assert (p.sim, p.gcs_bind, p.gcs_remote, p.api_bind, p.api_remote) == expected
    assert system_id(i) == i + 1


def test_free_ports_keep_the_layout_a_base_per_link_plus_i():
    ports = StackPorts.allocate(3)
    for i in range(3):
        p = ports.vehicle(i)
        assert (p.sim, p.gcs_bind, p.api_bind, p.api_remote) == (ports.sim + i, ports.gcs_bind + i,
                                                                 ports.api_bind + i, ports.api_remote + i)
        assert p.gcs_remote == ports.gcs_remote  # one ground station sees all
    every = [getattr(ports.vehicle(i), k) for i in range(3) for k in ("sim", "gcs_bind", "api_bind", "api_remote")]
    every += [ports.gcs_remote, ports.zenoh]
    assert len(set(every)) == len(every) == 14  # no port used twice
    one = StackPorts.allocate()
    assert one.vehicle(0) == vehicle_ports(0, one.sim, one.gcs_bind, one.gcs_remote, one.api_bind, one.api_remote)


def test_names_stay_quad_alone_and_are_numbered_in_a_fleet():
    assert vehicle_names(1) == ["quad"]
    assert vehicle_names(3) == ["quad0", "quad1", "quad2"]
    assert vehicle_names(2, ["red", "blue"]) == ["red", "blue"]
    for bad, why in ((["a"], "1 vehicle names for 2"), (["a", "a"], "must differ"), (["a", "b/c"], "one zenoh key")):
        with pytest.raises(ValueError, match=why):
            vehicle_names(2, bad)
    with pytest.raises(ValueError, match="1..254"):
        vehicle_names(0)


def test_origins_lie_in_a_row_spacing_apart_along_the_bearing():
    bearing = math.radians(30.0)
    o = origins_ned(4, 3.0, bearing)
    assert o[0] == (0.0, 0.0, 0.0)
    for i in range(4):
        assert o[i][0] == pytest.approx(3.0 * i * math.cos(bearing)) and o[i][2] == 0.0
        assert o[i][1] == pytest.approx(3.0 * i * math.sin(bearing))
        for j in range(i):
            assert math.dist(o[i], o[j]) == pytest.approx(3.0 * (i - j))


def test_spawns_never_overlap():
    touch = 2.0 * ARM
    check_spacing(DEFAULT_SPACING_M, touch)
    check_spacing(touch + 0.5, touch)  # just the clearance
    with pytest.raises(ValueError, match="at least 0.9446 m"):
        check_spacing(0.9, touch)
    # fly: every vehicle spawns at the same local point below the path start, its origin moved; the row runs
    # to the right of the start's heading.  The helix starts at (3, 0) heading west (NED yaw -90°): the row
    # runs north, and the spawns are 3 m apart along it
    cfg = FlightConfig(path="helix", vehicles=3)
    (n, e, d), yaw = cfg.spawn()
    assert (n, e, d) == pytest.approx((3.0, 0.0, 0.0)) and yaw == pytest.approx(-90.0)
    assert cfg.row_bearing_deg() == pytest.approx(0.0)
    row = origins_ned(3, cfg.spacing_m, math.radians(cfg.row_bearing_deg()))
    spawns = [(o[0] + n, o[1] + e, o[2] + d) for o in row]
    assert spawns == pytest.approx([(3.0, 0.0, 0.0), (6.0, 0.0, 0.0), (9.0, 0.0, 0.0)])
    assert min(math.dist(a, b) for k, a in enumerate(spawns) for b in spawns[k + 1:]) > touch + 0.5
    assert math.degrees(row_bearing(0.0)) == pytest.approx(90.0)  # facing north: the row runs east


def test_a_vehicles_home_is_the_worlds_moved_to_its_origin():
    home = Home()
    assert vehicle_home(home, (0.0, 0.0, 0.0)) is home
    moved = vehicle_home(home, (3.0, 4.0, 0.0))
    assert moved.lat_deg == pytest.approx(home.lat_deg + math.degrees(3.0 / EARTH_RADIUS_M), abs=1e-12)
    east_deg = math.degrees(4.0 / (EARTH_RADIUS_M * math.cos(math.radians(home.lat_deg))))
    assert moved.lon_deg == pytest.approx(home.lon_deg + east_deg, abs=1e-12) and moved.alt_m == home.alt_m


def test_files_get_the_vehicles_name_only_in_a_fleet(tmp_path):
    assert vehicle_file(tmp_path / "truth.bin", "quad", 1) == tmp_path / "truth.bin"
    assert vehicle_file(tmp_path / "truth.bin", "quad1", 3) == tmp_path / "truth_quad1.bin"


def test_separation_on_hand_made_tracks():
    """b comes along x to within 0.1 m of a and leaves again, c stays 10 m off: d_ab(t) = |2 - t| + 0.1,
    so the minimum is 0.1 m at t = 2; they touch (d < 2 x 0.2223 = 0.4446 m) while |2 - t| < 0.3446:
    the samples 1.75, 2.0 and 2.25, over at 2.5."""
    monitor = SeparationMonitor(["a", "b", "c"], [ARM] * 3)
    for k in range(17):
        t = 0.25 * k
        monitor.observe(t, [(0.0, 0.0, -3.0), (abs(2.0 - t) + 0.1, 0.0, -3.0), (0.0, 10.0, -3.0)])
    s = monitor.summary()
    assert s["min_separation_m"] == pytest.approx(0.1) and s["min_separation_t_s"] == 2.0
    assert s["min_separation_pair"] == ["a", "b"]
    assert s["contacts"] == [{"pair": ["a", "b"], "t_s": 1.75, "until_s": 2.5,
                              "min_distance_m": pytest.approx(0.1)}]


def test_a_contact_still_on_at_the_end_has_no_end():
    monitor = SeparationMonitor(["a", "b"], [0.25, 0.5])  # radii add: touch below 0.75 m
    monitor.observe(0.0, [(0.0, 0.0, 0.0), (0.8, 0.0, 0.0)])
    monitor.observe(0.1, [(0.0, 0.0, 0.0), (0.0, 0.0, 0.7)])
    assert [c.to_dict() for c in monitor.contacts] == [{"pair": ["a", "b"], "t_s": 0.1, "until_s": None,
                                                        "min_distance_m": pytest.approx(0.7)}]


def test_the_metrics_separation_places_each_truth_log_at_its_origin(tmp_path):
    """Two logs with the same local track (hovering at 0, 0, -2), origins 0.3 m apart north: in the
    world they are 0.3 m apart all along, a contact from the first row to the end."""
    paths = []
    for name, origin in (("quad0", [0.0, 0.0, 0.0]), ("quad1", [0.3, 0.0, 0.0])):
        path = tmp_path / f"truth_{name}.bin"
        writer = TruthLogWriter(path, {"fleet": {"vehicle": name, "origin_ned": origin}})
        for k in range(5):
            row = dict.fromkeys(COLUMNS, 0.0) | {"t": 0.004 * k, "down": -2.0}
            writer.append(tuple(row[c] for c in COLUMNS))
        writer.close()
        paths.append(path)
    s = separation(paths, [ARM, ARM])
    assert s["min_separation_m"] == pytest.approx(0.3)
    assert s["contacts"] == [{"pair": ["quad0", "quad1"], "t_s": 0.0, "until_s": None,
                              "min_distance_m": pytest.approx(0.3)}]


def test_vehicle_0_draws_the_runs_sensor_noise_and_the_others_their_own():
    import numpy as np

    from sitl.sensors import STREAM_DOMAIN, STREAMS, stream_rng

    alone = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(STREAM_DOMAIN, STREAMS.index("gyroscope"))))
    draws = [stream_rng(7, "gyroscope", i).standard_normal(4) for i in range(3)]
    assert np.array_equal(draws[0], alone.standard_normal(4))  # what a single vehicle always drew
    assert not np.array_equal(draws[1], draws[0]) and not np.array_equal(draws[2], draws[1])
