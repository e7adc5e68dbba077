"""``quadpath plot``: the figures of one run folder, from the folder alone.

The run folders are synthesised with the real writers (TruthLogWriter, FlightRecord, EstimateLogWriter):
a vehicle on the paper's helix, ``offset_m`` outside it along the principal normal (which, for an
outward offset, is the distance to the helix exactly), at the tangent heading plus ``yaw_offset_deg``.
No flight is needed; the numbers the figures are drawn from are known by construction.  One short
real flight (3 m of line) checks the figures of the folder ``quadpath fly`` really leaves."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
from matplotlib import image

from guidance.registry import build_path
from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.estimate_log import EstimateLogWriter
from quadpath_interfaces.flight_record import FlightRecord
from quadpath_interfaces.frames import flip, flip_yaw
from quadpath_interfaces.truth import AIR_VELOCITY_COLUMNS, TruthLog, TruthLogWriter
from tools.cli import main
from tools.plots import run as plots

RATE_HZ = 50.0  # rows per simulated s: coarser than the simulator's 250 Hz, the same layout
HOVER_S = 2.0  # before the hand-over and after the landing
SPEED_MPS = 0.5
BASE_FIGURES = {"track_3d.png", "distance_yaw.png", "speed_altitude.png", "motors.png"}


def write_run(folder, follower="nlgl", output="velocity-altitude-yaw", offset_m=0.05, yaw_offset_deg=0.0,
              laps=1.0, campaign=False, estimate_offset_m=None, air=False):
    """A run folder like ``quadpath fly``'s (or, with ``campaign``, an experiment run's: a duration, no
    metrics.json, no config.json).  Returns the course flown."""
    af = load_airframe()
    course = build_path("helix", {}).for_laps(laps)
    lap_m = course.arc_length(course.gamma_start, course.gamma_start + course.lap_gamma)
    follow_s = laps * lap_m / SPEED_MPS
    t_follow, t_land = HOVER_S, HOVER_S + follow_s
    n = int(round((t_land + HOVER_S) * RATE_HZ)) + 1
    t = np.arange(n) / RATE_HZ
    gamma = course.gamma_start + np.clip((t - t_follow) / follow_s, 0.0, 1.0) * laps * course.lap_gamma
    points = course.points(gamma)
    radial = np.column_stack((np.cos(gamma), np.sin(gamma), np.zeros(n)))  # the helix's outward normal
    position = points + offset_m * radial
    heading = np.array([course.heading(float(g)) for g in gamma])
    velocity = np.gradient(position, t, axis=0)
    hover = af.hover_rpm
    columns = (*AIR_VELOCITY_COLUMNS,) if air else ()
    writer = TruthLogWriter(folder / "truth.bin", {"airframe": af.name, "wind": {"model": "dryden" if air else "none"},
                                                    "hil_period_us": 20000}, extra_columns=columns)
    for i in range(n):
        north, east, down = flip(*position[i])
        vn, ve, vd = flip(*velocity[i])
        wobble = 0.02 * hover * math.sin(2.0 * t[i])  # motors 1, 3 up, 2, 4 down: a yaw torque
        rpm = [hover + wobble, hover - wobble, hover + wobble, hover - wobble]
        cmd = [af.percent_for_rpm(r) for r in rpm]
        row = [t[i], north, east, down, vn, ve, vd, 0.0, 0.0, flip_yaw(heading[i] + math.radians(yaw_offset_deg)),
               0.0, 0.0, 0.0, 0.0, 0.0, 0.0, *rpm, *cmd, 0.1 if air else 0.0, 0.0, 0.0, 1.0, 0.0]
        if air:
            row += [1.0 + 0.2 * math.sin(t[i]), 0.5, 0.0]
        writer.append(row)
    writer.close()
    record = FlightRecord(follower=follower, path="helix", path_spec=course.spec(), lap_gamma=course.lap_gamma,
                          rate_hz=50.0, lockstep=True, phase="done", follower_output=output,
                          params={"v_path_mps": SPEED_MPS},
                          events={"prepare": 0.0, "follow": t_follow, **({} if campaign else {"land": t_land})},
                          laps=None if campaign else laps, duration_s=follow_s if campaign else None)
    record.write(folder / "guidance.json")
    if not campaign:
        (folder / "metrics.json").write_text(json.dumps({"follower": follower, "completed": True}))
    if estimate_offset_m is not None:
        est = EstimateLogWriter(folder / "estimate.bin")
        for i in range(0, n, 2):
            north, east, down = flip(*position[i])
            est.append([t[i], north + estimate_offset_m, east, down, 0.0, 0.0, 0.0, 0.0, 0.0,
                        flip_yaw(heading[i])])
        est.close()
    return course


def pixels(path):
    return image.imread(str(path))


def assert_png(path):
    raw = path.read_bytes()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n", path
    assert 10_000 < len(raw) < 1_000_000, (path, len(raw))  # a real figure, not a blank or a monster
    height, width = pixels(path).shape[:2]
    assert width >= 600 and height >= 400, (path, width, height)


def test_a_run_folder_gets_every_figure_it_has_data_for_as_a_real_png(tmp_path):
    write_run(tmp_path, offset_m=0.05, yaw_offset_deg=4.0)
    written = {p.name for p, _ in plots.plot_run(tmp_path)}
    assert written == BASE_FIGURES  # no EKF, no wind, not control-oriented: nothing more
    for name in written:
        assert_png(tmp_path / "plots" / name)


def test_the_track_is_the_metrics_track_of_the_folder(tmp_path):
    write_run(tmp_path, offset_m=0.05, yaw_offset_deg=4.0)
    run = plots.load_run(tmp_path)
    assert run.track is not None and len(run.laps) == 1
    assert run.laps[0]["mean_distance_m"] == pytest.approx(0.05, abs=1e-4)  # the offset along the normal
    assert run.laps[0]["mean_yaw_error_deg"] == pytest.approx(4.0, abs=0.05)
    t0, t1 = run.lap_times[0]
    assert t0 == pytest.approx(HOVER_S) and t1 == pytest.approx(run.record.events["land"], abs=2 / RATE_HZ)


def test_the_track_and_distance_figures_change_with_the_data(tmp_path):
    figures = ["track_3d", "distance_yaw"]
    for name, offset, only in (("near", 0.05, figures), ("far", 0.30, figures), ("near-again", 0.05, figures[1:])):
        (tmp_path / name).mkdir()
        write_run(tmp_path / name, offset_m=offset, yaw_offset_deg=4.0)
        plots.plot_run(tmp_path / name, only=only)
    near, far, again = (tmp_path / name / "plots" for name in ("near", "far", "near-again"))
    # the same data draws the same picture, so a difference below is the data's
    assert np.array_equal(pixels(near / "distance_yaw.png"), pixels(again / "distance_yaw.png"))
    for name in ("track_3d.png", "distance_yaw.png"):
        a, b = pixels(near / name), pixels(far / name)
        assert a.shape != b.shape or not np.array_equal(a, b), name


def test_thrust_and_torques_are_drawn_for_control_oriented_runs_only(tmp_path):
    cases = {"backstepping": ("backstepping", "thrust-torque"), "nlgl": ("nlgl", "velocity-altitude-yaw"),
             "plugin": ("my_pkg.followers:Mine", "thrust-torque")}  # a plugin's record says what it sends
    for name, (follower, output) in cases.items():
        (tmp_path / name).mkdir()
        write_run(tmp_path / name, follower=follower, output=output)
    written = {name: {p.name for p, _ in plots.plot_run(tmp_path / name, only=["thrust_torques"])} for name in cases}
    assert written["backstepping"] == written["plugin"] == {"thrust_torques.png"}
    assert written["nlgl"] == set()
    assert_png(tmp_path / "backstepping" / "plots" / "thrust_torques.png")


def test_thrust_and_torques_follow_eq_7_from_the_motor_speeds(tmp_path):
    write_run(tmp_path)
    af = load_airframe()
    truth = TruthLog.read(tmp_path / "truth.bin")
    delivered, commanded = plots.thrust_and_torques(truth, af)
    rpm = truth.columns("rpm1", "rpm2", "rpm3", "rpm4")
    # motors 1 and 3 spin one way, 2 and 4 the other; their rpm² differences cancel in thrust to first order
    assert np.allclose(delivered[:, 0], af.thrust_coefficient * (rpm ** 2).sum(axis=1))
    i = int(np.argmax(rpm[:, 0]))  # motors 1, 3 fastest: a yaw torque of c_Q Σ ±ω², roll and pitch none
    spin = af.spin_signs
    assert delivered[i, 3] == pytest.approx(-af.torque_coefficient * sum(s * w * w for s, w in zip(spin, rpm[i])))
    assert abs(delivered[i, 3]) > 1e-4 and abs(delivered[i, 1]) < 1e-9 and abs(delivered[i, 2]) < 1e-9
    hover = int(np.argmin(np.abs(rpm[:, 0] - af.hover_rpm)))
    assert delivered[hover, 0] == pytest.approx(af.weight, rel=1e-3)  # four motors at hover hold the weight
    assert np.allclose(commanded, delivered, rtol=1e-6, atol=1e-9)  # commands logged at the steady speeds


def test_an_ekf_run_gets_its_estimate_error_and_a_windy_one_its_wind(tmp_path):
    write_run(tmp_path, estimate_offset_m=0.1, air=True, laps=0.25)
    written = {p.name for p, _ in plots.plot_run(tmp_path, only=["estimate_error", "wind"])}
    assert written == {"estimate_error.png", "wind.png"}
    for name in ("estimate_error.png", "wind.png"):
        assert_png(tmp_path / "plots" / name)


def test_an_experiment_folder_of_runs_gets_one_folder_of_plots_per_run(tmp_path, capsys):
    runs = tmp_path / "steady" / "runs"
    for name in ("nlgl-hover", "carrot-hover"):
        (runs / name).mkdir(parents=True)
        write_run(runs / name, follower=name.split("-")[0], campaign=True, laps=0.5)
    (runs / "no-truth").mkdir()  # flown without --keep-truth: its record only
    FlightRecord.read(runs / "nlgl-hover" / "guidance.json").write(runs / "no-truth" / "guidance.json")
    assert main(["plot", str(tmp_path), "--only", "distance_yaw"]) == 0
    out, err = capsys.readouterr()
    for name in ("nlgl-hover", "carrot-hover"):
        assert {p.name for p in (tmp_path / "plots" / "steady" / "runs" / name).iterdir()} == {"distance_yaw.png"}
        assert f"steady/runs/{name}/distance_yaw.png" in out
    run = plots.load_run(runs / "nlgl-hover")
    assert len(run.laps) == 1 and run.laps[0]["gamma_travelled"] == pytest.approx(math.pi, abs=0.01)  # half a lap
    assert "no-truth: no truth.bin" in err and "--keep-truth" in err
    assert "\r" not in err  # no TTY here: no progress line


def test_plot_names_a_folder_without_runs_and_exits_2(tmp_path, capsys):
    assert main(["plot", str(tmp_path)]) == 2
    assert "no run folder" in capsys.readouterr().err


def test_plot_out_puts_the_figures_where_asked(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    write_run(tmp_path / "run", laps=0.25)
    assert main(["plot", str(tmp_path / "run"), "--out", str(tmp_path / "figures"), "--only", "motors.png"]) == 0
    assert {p.name for p in (tmp_path / "figures").iterdir()} == {"motors.png"}
    out = capsys.readouterr().out
    assert out.splitlines()[0] == f"quadpath plot: 1 figure(s) in {tmp_path / 'figures'}"
    assert "motors.png" in out.splitlines()[1] and "KB" in out.splitlines()[1]
    assert not (tmp_path / "run" / "plots").exists()


def test_a_long_series_is_thinned_without_losing_its_peaks():
    t = np.arange(100_001) / 1000.0
    y = np.sin(t)
    y[50_003], y[70_001] = 5.0, -4.0  # one sample wide each
    tt, yy = plots.envelope(t, y, 2000)
    assert len(tt) <= 2002 and np.all(np.diff(tt) >= 0)
    assert yy.max() == 5.0 and tt[np.argmax(yy)] == t[50_003]
    assert yy.min() == -4.0 and tt[np.argmin(yy)] == t[70_001]
    short = np.arange(10.0)
    assert plots.envelope(short, short, 2000)[1] is short  # short series as they are


def test_progress_from_plot_reaches_a_given_listener(tmp_path):
    (tmp_path / "run").mkdir()
    write_run(tmp_path / "run", laps=0.25)
    heard = io.StringIO()
    plots.plot_folder(tmp_path / "run", progress=lambda text: heard.write(text + "\n"), only=["motors", "wind"])
    assert heard.getvalue().splitlines() == ["run 1/1 · plot run: reading the truth log and the track",
                                             "run 1/1 · plot run: the track against the path 0%",
                                             "run 1/1 · plot run: motors.png (1/2)",
                                             "run 1/1 · plot run: wind.png (2/2)"]  # asked for, though none drawn


def test_an_unknown_figure_is_refused_with_the_list(tmp_path, capsys):
    assert main(["plot", str(tmp_path), "--only", "track3d"]) == 2
    err = capsys.readouterr().err
    assert "no figure named track3d" in err and all(name in err for name in plots.FIGURE_NAMES)


def test_the_help_names_every_figure(capsys):
    with pytest.raises(SystemExit):
        main(["plot", "--help"])
    out = capsys.readouterr().out
    assert all(name in out for name in plots.FIGURE_NAMES)


@pytest.mark.integration
def test_the_folder_a_real_flight_leaves_plots_with_its_thrust_and_torques(run_dir, capsys):
    assert main(["fly", "--follower", "backstepping", "--path", "line", "--path-set", "start=[0, 0, 2]",
                 "--path-set", "length_m=3", "--start", "hover", "--finish", "hover", "--quiet-gcs",
                 "--out", str(run_dir)]) == 0
    capsys.readouterr()
    assert main(["plot", str(run_dir)]) == 0
    out, err = capsys.readouterr()
    written = {p.name for p in (run_dir / "plots").iterdir()}
    assert written == BASE_FIGURES | {"thrust_torques.png"}  # Algorithm 1 sends thrust and torques
    for name in written:
        assert_png(run_dir / "plots" / name)
        assert name in out
    assert "\r" not in err  # the flight and the plot ran without a TTY: no status line
    run = plots.load_run(run_dir)
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert [lap["mean_distance_m"] for lap in run.laps] == [lap["mean_distance_m"] for lap in metrics["laps"]]
