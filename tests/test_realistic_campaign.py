"""The realistic campaign's plan, tables, rankings and report, on flights made up in the test (the
campaign's flights themselves are `quadpath experiment realistic`; each kind is flown elsewhere in
the suite)."""

from __future__ import annotations

import json

import pytest

from tools.experiments.realistic import CALM, CONDITIONS, IDEAL, TURBULENT, aggregate, plan, rank_changes, run_realistic

# last-lap mean distance per (follower, condition): BS best when ideal, worst with the EKF
MADE_UP = {("backstepping", IDEAL.name): 1e-5, ("nlgl", IDEAL.name): 0.02,
           ("backstepping", CALM.name): 0.09, ("nlgl", CALM.name): 0.04,
           ("backstepping", TURBULENT.name): 0.12, ("nlgl", TURBULENT.name): 0.06}


def made_up_flight(cfg, run_dir):
    d = MADE_UP[(cfg.follower, next(c.name for c in CONDITIONS if all(getattr(cfg, k) == v
                                                                     for k, v in c.overrides.items())))]
    d *= 1.0 + 0.1 * cfg.seed  # the seeds differ
    est = None if cfg.estimator == "truth" else 0.03
    return {"completed": not (cfg.follower == "nlgl" and cfg.seed == 2 and cfg.wind != "none"),
            "mean_distance_m": d, "max_distance_m": 3 * d, "mean_abs_yaw_error_deg": 1.0, "lap_time_s": 40.0,
            "mean_speed_mps": 0.5, "control_effort": 1.0, "estimation_position_rms_m": est,
            "estimation_yaw_rms_deg": None if est is None else 0.5, "wall_time_s": 1.0, "realtime_factor": 3.0}


def test_plan_flies_the_ideal_case_once_and_every_seed_of_the_others(tmp_path):
    runs = plan(["nlgl", "backstepping"], (1, 2), tmp_path)
    assert len(runs) == 2 * (1 + 2 + 2)
    ideal = [r for r in runs if r.condition is IDEAL]
    assert [(r.config.sensors, r.config.estimator, r.config.wind) for r in ideal] == [("ideal", "truth", "none")] * 2
    turbulent = [r for r in runs if r.condition is TURBULENT]
    assert {r.config.wind for r in turbulent} == {"dryden:3"} and {r.seed for r in turbulent} == {1, 2}
    assert all(r.config.path == "helix" and r.config.sensors == "px4-sitl" and r.config.estimator == "ekf"
               for r in runs if r.condition is not IDEAL)
    assert len({r.run_dir for r in runs}) == len(runs)  # every flight its own folder


def test_aggregate_and_ranking_move_with_the_conditions():
    rows = [{"follower": f, "condition": c, "completed": True, "mean_distance_m": d, **{k: None for k in (
        "max_distance_m", "mean_abs_yaw_error_deg", "lap_time_s", "mean_speed_mps", "control_effort",
        "estimation_position_rms_m", "estimation_yaw_rms_deg")}} for (f, c), d in MADE_UP.items()]
    rows.append({**rows[0], "mean_distance_m": 3e-5})  # a second backstepping ideal run
    table = aggregate(rows, ["nlgl", "backstepping"], [c.name for c in CONDITIONS])
    assert table[IDEAL.name]["backstepping"]["mean_distance_m"] == pytest.approx(2e-5)
    assert table[IDEAL.name]["backstepping"]["mean_distance_m_range"] == [1e-5, 3e-5]
    moves = {(m["condition"], m["follower"]): m for m in rank_changes(table, IDEAL.name)}
    assert moves[(CALM.name, "backstepping")]["place_baseline"] == 1
    assert moves[(CALM.name, "backstepping")]["place"] == 2
    assert moves[(CALM.name, "nlgl")]["distance_ratio"] == pytest.approx(2.0)


def test_the_campaign_writes_its_results_csv_figure_and_report(tmp_path):
    results = run_realistic(tmp_path, ["nlgl", "backstepping"], (1, 2), jobs=2, flight=made_up_flight, in_process=True)
    out = tmp_path / "realistic"
    saved = json.loads((out / "results.json").read_text())
    assert saved["rankings"][IDEAL.name] == ["backstepping", "nlgl"]
    assert saved["rankings"][CALM.name] == ["nlgl", "backstepping"]
    # a run that did not complete counts against its follower's place and is listed
    assert saved["table"][TURBULENT.name]["nlgl"]["completed"] == 1
    assert saved["rankings"][TURBULENT.name] == ["backstepping", "nlgl"]
    assert results["failed_runs"] == ["nlgl-ekf-dryden3-s2"]
    assert len((out / "runs.csv").read_text().splitlines()) == 1 + 10
    assert (out / "realistic_distance.png").stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "Backstepping 1 → 2" in report  # the rank move, read from the numbers
    assert "more than the estimate's error explains" in report  # BS: 10 cm on an estimate 3 cm off
    assert "nlgl-ekf-dryden3-s2: 0 of 2 laps found on the truth log" in report  # why it did not complete
    assert "nlgl-ekf-dryden3-s2" in report
