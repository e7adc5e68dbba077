"""``--sensors PROFILE`` on the command line: a bad profile is one line and exit 2 before any process
starts (fly, up, experiment, python -m sitl); a good one reaches the simulator's arguments."""

import pytest

from guidance.flight_plan import Tolerances
from sitl.__main__ import main as sitl_main
from tools.cli import build_parser, main
from tools.flight import estimate_params, estimator_params, settle_tolerances


@pytest.mark.parametrize("argv", [
    ["fly", "--sensors", "px5"],
    ["up", "--sensors", "px5"],
    ["experiment", "steady", "--out", "{tmp}", "--sensors", "px5"],
])
def test_an_unknown_profile_is_refused_before_anything_starts(argv, tmp_path, capsys):
    assert main([a.replace("{tmp}", str(tmp_path)) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown sensor profile 'px5'" in err and "ideal, px4-sitl" in err and "\n" not in err
    assert list(tmp_path.iterdir()) == []  # no run folder, no process


def test_a_bad_profile_file_names_its_key(tmp_path, capsys):
    bad = tmp_path / "mine.toml"
    bad.write_text("[gyroscope]\nnoise_densty = 1e-4\n")
    assert main(["fly", "--sensors", str(bad), "--out", str(tmp_path / "run")]) == 2
    assert "unknown key gyroscope.'noise_densty'" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
    assert sitl_main(["--sensors", str(bad), "--no-zenoh", "--port", "0"]) == 2


def test_the_defaults():
    parse = build_parser().parse_args
    assert parse(["fly"]).sensors == "ideal"  # the paper's case
    assert parse(["experiment", "all", "--out", "x"]).sensors == "ideal"
    assert parse(["up"]).sensors == "px4-sitl" and parse(["up"]).estimator == "ekf"  # what a PX4 user expects
    assert parse(["fly"]).estimator == "truth"
    assert parse(["fly", "--sensors", "px4-sitl"]).sensors == "px4-sitl"


def test_the_launcher_tells_the_ekf_the_profiles_declination_and_gps_delay():
    """px4-sitl: the WMM field at Zürich, 3.3° east, and Gazebo's 120 ms GPS delay; ideal: a field
    (0.21, 0, 0.43) G due north (0°) and an undelayed GPS."""
    assert estimator_params("px4-sitl") == ["--param", "EKF2_MAG_DECL=3.3", "--param", "EKF2_GPS_DELAY=120"]
    assert estimator_params("ideal") == ["--param", "EKF2_MAG_DECL=0", "--param", "EKF2_GPS_DELAY=0"]


def test_ground_truth_takes_its_acceleration_from_the_truth_when_the_accelerometer_is_not_exact():
    assert estimate_params("truth", "ideal") == []  # exact already: the paper's flights unchanged
    assert estimate_params("truth", "px4-sitl") == ["--param", "QP_EST_ACC=1"]
    assert estimate_params("ekf", "px4-sitl") == ["--param", "QP_EST=1", *estimator_params("px4-sitl")]


def test_the_settle_before_the_path_is_one_the_wind_and_the_estimator_allow():
    """fly's guidance and the fixture's ``stack.tolerances`` take it from one place."""
    assert settle_tolerances("none", "truth") == settle_tolerances("paper", "truth") == Tolerances()  # 5 cm, 5 cm/s
    on_ekf = settle_tolerances("none", "ekf")
    assert (on_ekf.settle_distance_m, on_ekf.settle_speed_mps) == (0.2, 0.1)
    for wind in ("constant:2,0", "dryden:5"):  # a velocity wind, whatever the estimator
        windy = settle_tolerances(wind, "ekf")
        assert (windy.settle_distance_m, windy.settle_speed_mps) == (0.5, 0.5)
    assert on_ekf.settle_time_s == Tolerances().settle_time_s  # only the two bounds widen
