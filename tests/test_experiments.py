"""The experiment campaigns: the indicators of eqs. (47)-(50) on series with hand-derived answers,
the campaigns' initial states, and a short transient-x campaign flown on real stacks."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.truth import TruthLog
from tools.experiments import run_campaigns
from tools.experiments.base import PATH_START, TANGENT_YAW_DEG, hover_spec
from tools.experiments.evidence import drag_airframe
from tools.experiments.transient import (
    TransientXCampaign,
    TransientYawCampaign,
    transient_start_yaw_deg,
)
from tools.indicators import (
    MIN_CONVERGED_TAIL_S,
    control_effort,
    convergence_index,
    distance_integral,
    transient_indicators,
)
from tools.metrics import PAPER_TABLE6
from tools.runner import Job, WarmStack


# --- eqs. (47)-(50) on synthetic series ----------------------------------------------------------
def synthetic_run():
    """11 samples, 1 s apart.  d falls through the threshold 10 × 0.02 = 0.2 m; d[6] = 0.2 exactly is
    *not* below it, so the converged tail starts at sample 7.  Motor 1 ramps 1 %/s until t = 7 then
    holds; motor 2 holds; motor 3 falls 2 %/s; motor 4 alternates ±4 % about 50 % (8 %/s)."""
    t = np.arange(11.0)
    d = np.array([5.0, 4.0, 3.0, 2.0, 1.0, 0.5, 0.2, 0.1, 0.1, 0.1, 0.1])
    gamma = 0.1 * t
    u = np.column_stack((np.minimum(t, 7.0), np.full(11, 50.0), 100.0 - 2.0 * t, 50.0 + 4.0 * (-1.0) ** t))
    return t, d, gamma, u


def test_indicators_of_a_converging_run_match_the_hand_derivation():
    t, d, gamma, u = synthetic_run()
    ind = transient_indicators(t + 100.0, d, gamma, u, d_ss=0.02, min_tail_s=2.0)  # t_init = 100 s
    assert ind.converged
    assert ind.threshold_m == pytest.approx(0.2)
    assert ind.t_conv_s == pytest.approx(7.0)  # eq. (47), measured from the run's start
    # eq. (48): trapezoids 4.5 + 3.5 + 2.5 + 1.5 + 0.75 + 0.35 + 0.15
    assert ind.d_int_m_s == pytest.approx(13.25)
    # eq. (49) over [0, 7]: (1 + 0 + 2 + 8) / 4 in every interval
    assert ind.c_eff_pct_per_s == pytest.approx(2.75)
    # over the whole run motor 1 stops ramping for the last 3 intervals: (7 × 2.75 + 3 × 2.5) / 10
    assert ind.c_eff_run_pct_per_s == pytest.approx(2.675)
    assert ind.gamma_conv_rad == pytest.approx(0.7)  # eq. (50)


def test_a_run_that_ends_above_the_threshold_has_not_converged():
    t, d, gamma, u = synthetic_run()
    d[-1] = 0.3  # one excursion at the very end
    ind = transient_indicators(t, d, gamma, u, d_ss=0.02, min_tail_s=0.0)
    assert not ind.converged
    assert ind.t_conv_s is None and ind.d_int_m_s is None and ind.c_eff_pct_per_s is None
    assert ind.gamma_conv_rad is None
    assert ind.c_eff_run_pct_per_s is not None  # the whole run's effort is still known


def test_a_crossing_too_close_to_the_end_is_not_trusted():
    t, d, _, _ = synthetic_run()
    assert convergence_index(t, d, 0.2, min_tail_s=3.0) == 7  # 10 − 7 = 3 s of tail: enough
    assert convergence_index(t, d, 0.2, min_tail_s=3.5) is None


def test_a_run_converged_from_its_first_sample():
    t, _, gamma, u = synthetic_run()
    d = np.full(11, 0.01)
    ind = transient_indicators(t, d, gamma, u, d_ss=0.02, min_tail_s=2.0)
    assert ind.converged and ind.t_conv_s == 0.0 and ind.d_int_m_s == 0.0 and ind.gamma_conv_rad == 0.0
    assert ind.c_eff_pct_per_s is None  # no interval to differentiate over (the paper's x = 3 caveat)


def test_uneven_steps_and_nan_distances():
    t = np.array([0.0, 1.0, 3.0, 4.0])
    d = np.array([2.0, 2.0, 0.0, 0.0])
    assert convergence_index(t, d, 1.0, min_tail_s=0.0) == 2
    assert distance_integral(t, d, 2) == pytest.approx(2.0 * 1.0 + 1.0 * 2.0)
    d[3] = math.nan  # a lost sample is not a converged one
    assert convergence_index(t, d, 1.0, min_tail_s=0.0) is None


def test_control_effort_uses_each_interval_own_length():
    t = np.array([0.0, 0.5, 2.5])
    u = np.array([[0.0] * 4, [1.0] * 4, [3.0] * 4])  # 2 %/s then 1 %/s on every motor
    assert control_effort(t, u, 0, 2) == pytest.approx(1.5)
    assert control_effort(t, u, 1, 1) is None


# --- initial states -------------------------------------------------------------------------------
def test_runs_are_specified_in_ned_from_the_paper_frame():
    spec = hover_spec("s", "nlgl", (3.0, 0.5, 3.0), 90.0, 10.0)
    assert spec.position_ned == (3.0, -0.5, -3.0)
    assert spec.yaw_deg == -90.0
    assert TANGENT_YAW_DEG == pytest.approx(90.0)
    assert PATH_START == pytest.approx((3.0, 0.0, 3.0))


def test_the_geometric_followers_start_facing_their_vtp():
    # NLGL farther than L from the path aims at the closest point, the path start (3, 0, 3)
    assert transient_start_yaw_deg("nlgl", (6.0, 0.0, 3.0)) == pytest.approx(180.0, abs=1e-6)
    assert transient_start_yaw_deg("nlgl", (0.5, 0.0, 3.0)) == pytest.approx(0.0, abs=1e-6)
    # the carrot is δ = 0.59 m of arc past the closest point: γ = 0.59 / √(3² + 1²)
    g = 0.59 / math.sqrt(10.0)
    expected = math.degrees(math.atan2(3.0 * math.sin(g), 3.0 * math.cos(g) - 6.0))
    assert transient_start_yaw_deg("carrot", (6.0, 0.0, 3.0)) == pytest.approx(expected, abs=0.05)
    assert transient_start_yaw_deg("backstepping", (6.0, 0.0, 3.0)) == 90.0


def test_the_paper_sweeps():
    assert TransientXCampaign().initial_conditions() == pytest.approx([0.5 * k for k in range(1, 13)])
    assert TransientYawCampaign().initial_conditions() == pytest.approx([22.5 * k for k in range(9)])
    assert TransientXCampaign().figure_values() == (0.5, 6.0)
    assert TransientXCampaign([2.5, 3.5]).figure_values() == (2.5, 3.5)


def test_the_drag_airframe_differs_from_table5_by_its_drag_only(tmp_path):
    path = drag_airframe(tmp_path, 0.07)
    drag, base = load_airframe(path), load_airframe("table5")
    assert drag.linear_drag == (0.07, 0.07, 0.07) and base.linear_drag == (0.0, 0.0, 0.0)
    assert {k: v for k, v in drag.__dict__.items() if k not in ("linear_drag", "name")} == \
        {k: v for k, v in base.__dict__.items() if k not in ("linear_drag", "name")}


# --- flown on real stacks -------------------------------------------------------------------------
SHORT_X0_M = [2.5, 3.5]  # half a metre inside and outside the helix
SHORT_DURATION_S = 20.0
SHORT_FOLLOWERS = ["backstepping", "carrot"]


@pytest.mark.integration
def test_a_short_transient_x_campaign(tmp_path):
    d_ss = {f: PAPER_TABLE6[f]["mean_distance_m"] for f in SHORT_FOLLOWERS}  # no steady campaign needed
    summary = run_campaigns(["transient-x"], tmp_path, SHORT_FOLLOWERS, jobs=2,
                            campaigns={"transient-x": TransientXCampaign(SHORT_X0_M, SHORT_DURATION_S)},
                            d_ss=d_ss)
    assert summary["flown"] == ["transient-x"]
    on_disk = json.loads((tmp_path / "transient-x" / "results.json").read_text())
    assert json.loads((tmp_path / "results.json").read_text())["campaigns"]["transient-x"]["runs"] == on_disk["runs"]
    runs = on_disk["runs"]
    assert len(runs) == 4 and on_disk["failed_runs"] == []
    assert {(r["follower"], r["value"]) for r in runs} == {(f, x) for f in SHORT_FOLLOWERS for x in SHORT_X0_M}
    for r in runs:
        ind = r["indicators"]
        for key in ("t_conv_s", "d_int_m_s", "c_eff_pct_per_s", "gamma_conv_rad", "c_eff_run_pct_per_s"):
            assert isinstance(ind[key], float) and math.isfinite(ind[key]), (r["name"], key, ind[key])
        assert ind["converged"] and 0.0 < ind["t_conv_s"] < SHORT_DURATION_S - MIN_CONVERGED_TAIL_S
        assert ind["threshold_m"] == pytest.approx(10.0 * d_ss[r["follower"]])
        assert ind["d_int_m_s"] > 0.0 and ind["c_eff_pct_per_s"] > 0.0
        # the series on disk give the same indicators: CSV and results.json tell one story
        series = np.genfromtxt(tmp_path / r["csv"], delimiter=",", names=True)
        assert series["t_s"][0] == 0.0 and series["t_s"][-1] == pytest.approx(SHORT_DURATION_S, abs=0.01)
        assert series["distance_m"][0] == pytest.approx(0.5, abs=1e-3)  # started half a metre off
        again = transient_indicators(series["t_s"], series["distance_m"], series["gamma_rad"],
                                     np.column_stack([series[f"u_m{i}_pct"] for i in range(1, 5)]),
                                     d_ss[r["follower"]])
        assert again.t_conv_s == pytest.approx(ind["t_conv_s"])
        assert again.d_int_m_s == pytest.approx(ind["d_int_m_s"], rel=1e-6)
        # the start condition of §5.3: BS at 90°, the carrot facing its VTP
        expected_yaw = transient_start_yaw_deg(r["follower"], (r["value"], 0.0, 3.0))
        assert r["start_yaw_paper_deg"] == pytest.approx(expected_yaw)
    figures = on_disk["figures"]
    assert "fig08_indicators.png" in figures and len(figures) >= 4
    for name in figures:
        png = tmp_path / "transient-x" / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    report = (tmp_path / "report.md").read_text()
    assert "transient-x/fig08_indicators.png" in report and "Transient regime, initial x" in report


@pytest.mark.integration
@pytest.mark.timeout(600)
def test_the_steady_campaign_on_one_warm_stack_gives_table6(tmp_path):
    """§5.2 as ``experiment all`` flies it, both runs on one stack: the second starts ~92 s into the
    stack's clock, and Table 6's computational effort replays its lap from the truth log on the
    run's clock (read on the stack's, it found no rows and ``experiment all`` stopped there)."""
    summary = run_campaigns(["steady"], tmp_path, ["nlgl", "carrot"], jobs=1)
    assert summary["flown"] == ["steady"]
    result = json.loads((tmp_path / "steady" / "results.json").read_text())
    assert result["failed_runs"] == []
    table = result["table6"]
    for f in ("nlgl", "carrot"):
        ours, paper = table[f]["ours"], table[f]["paper"]
        assert ours["lap_time_s"] == pytest.approx(paper["lap_time_s"], rel=0.05)
        assert ours["mean_distance_m"] < 0.03 and ours["mean_abs_yaw_error_deg"] < 4.0
    truth_starts = sorted(TruthLog.read(run).header.get("start_time_s", 0.0)
                          for run in (tmp_path / "steady" / "runs").glob("*/truth.bin"))
    assert len(truth_starts) == 2 and truth_starts[1] > 80.0  # one stack: the second run began ~92 s in
    effort = result["computational_effort"]
    assert effort["reference"] == "nlgl" and effort["physics_us_per_step"] > 0.0
    for f in ("nlgl", "carrot"):
        timed = effort["followers"][f]
        assert timed["calls_timed"] > 0.9 * PAPER_TABLE6[f]["lap_time_s"] * timed["rate_hz"]  # the whole lap
        assert math.isfinite(timed["us_per_call"]) and timed["us_per_call"] > 0.0
    assert effort["followers"]["nlgl"]["normalised"] == pytest.approx(1.0)
    assert "fig07_steady_lap_3d.png" in result["figures"]
    assert "Table 6" in (tmp_path / "report.md").read_text()


@pytest.mark.integration
def test_a_warm_stack_survives_a_refused_run_and_stops_every_process(tmp_path):
    bad = Job("t", "nlgl", "L < 0", None, hover_spec("bad", "nlgl", PATH_START, 90.0, 2.0,
                                                        {"lookahead_m": -1.0}), tmp_path / "bad")
    good = Job("t", "nlgl", "path start", None, hover_spec("good", "nlgl", PATH_START, 90.0, 2.0),
               tmp_path / "good")
    warm = WarmStack(tmp_path / "stacks", "test-warm")
    try:
        outcomes = [warm.fly(bad), warm.fly(good)]
        stacks = warm.started
        assert len(stacks) == 2  # the refused run's stack was replaced
        assert all(p.running() for p in stacks[1].stack.processes.values())
        assert stacks[1].vehicle == "test-warm-2"  # each stack its own zenoh name
    finally:
        warm.close()
    assert [o.ok for o in outcomes] == [False, True]
    assert "refused" in outcomes[0].failure
    assert outcomes[1].track is not None and len(outcomes[1].track) > 400  # 2 s at 250 Hz
    assert outcomes[1].track.t[0] >= 0.0 and outcomes[1].track.t[-1] <= 2.0 + 0.1  # measured on the run's clock
    processes = [p for s in stacks for p in s.stack.processes.values()]
    assert len(processes) == 6 and not any(p.running() for p in processes)  # 2 stacks x 3 programs
