"""The report's claims are computed from the results: rendered from a small synthetic summary (no
flying), each checked claim follows the numbers it is made of."""

from __future__ import annotations

import math

import pytest

from tools.formatting import distance, is_number, number
from tools.metrics import PAPER_TABLE6, PAPER_TABLE7
from tools.report import write_report
from tools.report.common import pi_fraction, timing_law
from tools.report.table6 import table6_findings
from tools.report.transient import sweep_text
from tools.report.wind import wind_findings

FOLLOWERS = ("backstepping", "feedback-linearisation", "nlgl", "carrot")


def lap_row(lap, d, yaw, speed, signed=None, offset=-0.016, **extra) -> dict:
    return {"lap_time_s": lap, "mean_distance_m": d, "mean_abs_yaw_error_deg": yaw, "mean_speed_mps": speed,
            "max_distance_m": 2 * d, "mean_yaw_error_deg": yaw if signed is None else signed,
            "mean_radial_offset_m": offset, **extra}


def steady(bs_params: dict | None = None) -> dict:
    ours = {"backstepping": lap_row(37.70, 2.4e-5, 0.16, 0.527, -0.16, -2.4e-5),
            "feedback-linearisation": lap_row(37.70, 7.5e-8, 0.01, 0.527, 0.01, 1e-8),
            "nlgl": lap_row(39.62, 0.0168, 2.73, 0.499), "carrot": lap_row(39.63, 0.0168, 2.75, 0.499)}
    effort = {"nlgl": (171.0, 50.0), "carrot": (90.0, 50.0), "backstepping": (155.0, 250.0),
              "feedback-linearisation": (260.0, 250.0)}
    followers = {f: {"us_per_call": us, "rate_hz": hz, "us_per_sim_s": us * hz, "ratio_to_dynamics": us / 60.0,
                     "in_flight_us_per_call": 1.2 * us, "normalised": us / effort["nlgl"][0]}
                 for f, (us, hz) in effort.items()}
    for f, row in ours.items():
        row["computational_effort"] = followers[f]["normalised"]
    return {"table6": {f: {"ours": ours[f], "paper": PAPER_TABLE6[f]} for f in FOLLOWERS},
            "computational_effort": {"physics_us_per_step": 60.0, "followers": followers},
            "measured_lap": 2, "duration_s": 90.0, "jobs": 2, "figures": ["fig07_steady_lap_3d.png"],
            "runs": [{"follower": f, "params": dict(bs_params or {}) if f == "backstepping" else {}}
                     for f in FOLLOWERS]}


def evidence() -> dict:
    drag = {"backstepping": lap_row(37.70, 1.4e-3, 0.3, 0.527),
            "feedback-linearisation": lap_row(40.60, 5.1e-3, 0.2, 0.49),
            "nlgl": lap_row(40.40, 0.0199, 2.8, 0.4897), "carrot": lap_row(40.41, 0.0196, 2.8, 0.4896)}
    printed = {"backstepping": lap_row(37.70, 3e-5, 1.5, 0.527),
               "feedback-linearisation": lap_row(37.70, 1e-7, 3.1, 0.527)}
    printed_drag = {"backstepping": lap_row(37.70, 1.5e-3, 1.6, 0.527),
                    "feedback-linearisation": lap_row(40.60, 5.2e-3, 3.0, 0.49)}
    sweep = {f: {"0.5": {**lap_row(None, 0.05, 9.0, 0.5), "unstable": True, "laps_completed": 1},
                 "0.59": lap_row(39.6, 0.0168, 2.7, 0.499), "0.7": lap_row(39.6, 0.022, 2.7, 0.499),
                 "1": lap_row(39.6, 0.04, 2.7, 0.499)} for f in ("nlgl", "carrot")}
    return {"drag_n_per_mps": 0.07, "groups": {"drag": drag, "printed": printed, "printed-drag": printed_drag,
                                               "lookahead": sweep},
            "baseline": {f: v["ours"] for f, v in steady()["table6"].items()},
            "printed_variants": {"backstepping": {"omega_vee": "printed"},
                                 "feedback-linearisation": {"yaw_rate_reference": "printed"}},
            "figures": ["evidence_drag.png", "evidence_lookahead.png"]}


def indicator(t_conv, gamma=0.5, c_eff=2.0) -> dict | None:
    if t_conv is None:
        return {"threshold_m": 0.1, "converged": False, "t_conv_s": None, "d_int_m_s": None, "c_eff_pct_per_s": None,
                "gamma_conv_rad": None, "c_eff_run_pct_per_s": 1.0}
    return {"threshold_m": 0.1, "converged": True, "t_conv_s": t_conv, "d_int_m_s": t_conv / 4,
            "c_eff_pct_per_s": c_eff, "gamma_conv_rad": gamma, "c_eff_run_pct_per_s": 1.0}


def transient(name: str, values: list[float]) -> dict:
    t = {"backstepping": (6.0, 0.9, 8.0), "feedback-linearisation": (7.0, 1.1, 9.0), "nlgl": (40.0, 5.0, 1.0),
         "carrot": (13.0, 2.0, 1.2)}
    table = {f: {"values": list(values), "own_d_ss": [indicator(*t[f]) for _ in values],
                 "paper_d_ss": [indicator(t[f][0] / 2, t[f][1], t[f][2]) for _ in values]} for f in FOLLOWERS}
    table["nlgl"]["own_d_ss"][-1] = indicator(None)
    tag = "fig09" if name == "transient-x" else "fig12"
    return {"table": table, "duration_s": 60.0, "convergence_factor": 10.0, "min_converged_tail_s": 5.0,
            "d_ss_own_m": {f: steady()["table6"][f]["ours"]["mean_distance_m"] for f in FOLLOWERS},
            "d_ss_paper_m": {f: PAPER_TABLE6[f]["mean_distance_m"] for f in FOLLOWERS},
            "figures": [f"{tag}_{name}_{values[0]:g}_3d.png", f"{name}_{values[0]:g}_distance.png"],
            "runs": [{"follower": f, "params": {}, "c_eff_split_pct_per_s": {
                "first_s": 30.0 if f in ("backstepping", "feedback-linearisation") else 3.0,
                "rest_of_convergence": 0.5 if f in ("backstepping", "feedback-linearisation") else 1.0}}
                for f in FOLLOWERS]}


def wind() -> dict:
    def row(d, yaw, speed, gamma, radial, along, **extra):
        return {"mean_distance_m": d, "mean_abs_yaw_error_deg": yaw, "mean_speed_mps": speed, "gamma_travelled": gamma,
                "max_distance_m": 3 * d, "mean_distance_anywhere_m": extra.pop("anywhere", d),
                "mean_abs_yaw_error_anywhere_deg": yaw, "gamma_stalled_s": extra.pop("stalled", 0.0),
                "radial_offset_per_wind_accel_s2": radial, "speed_deficit_per_wind_accel_s": along}
    ours = {"backstepping": row(0.01, 0.5, 0.5, 16.6, 0.05, 0.02),
            "feedback-linearisation": row(2.5, 20.0, 0.2, 1.5, 1.6, 1.1, anywhere=0.35, stalled=60.0),
            "nlgl": row(0.09, 14.0, 0.48, 15.0, 0.1, 0.1), "carrot": row(0.08, 13.0, 0.48, 15.1, 0.1, 0.1)}
    return {"table7": {f: {"ours": ours[f], "paper": PAPER_TABLE7[f]} for f in FOLLOWERS}, "seed": 1,
            "duration_s": 100.0, "wind": {"mean_force_n": 0.5, "max_force_n": 0.98},
            "fl_static_response": {"radial_offset_per_wind_accel_s2": 1.72, "speed_deficit_per_wind_accel_s": 1.19,
                                   "stall_headwind_n": 0.59, "v_path_mps": 0.5},
            "figures": ["fig14_wind.png"], "runs": [{"follower": f, "params": {}} for f in FOLLOWERS]}


def summary(bs_params: dict | None = None, x_values=None) -> dict:
    campaigns = {"steady": steady(bs_params),
                 "transient-x": transient("transient-x", x_values or [0.5 * k for k in range(1, 13)]),
                 "transient-yaw": transient("transient-yaw", [22.5 * k for k in range(9)]),
                 "wind": wind(), "evidence": evidence()}
    return {"campaigns": campaigns, "flown": list(campaigns), "reused": [], "jobs": 2, "wall_time_s": 1.0,
            "followers": list(FOLLOWERS)}


# --- the claims -------------------------------------------------------------------------------------
def test_the_backstepping_lap_comes_from_the_helix_radius_and_v_path(tmp_path):
    s = summary(bs_params={"v_path_mps": 0.6})
    law = table6_findings(s["campaigns"]["steady"], s["campaigns"]["evidence"]).law
    assert law.radius_m == pytest.approx(3.0) and law.v_path_mps == pytest.approx(0.6)
    assert law.lap_s == pytest.approx(2 * math.pi * 3.0 / 0.6)
    report = write_report(tmp_path, s).read_text()
    assert f"2πA/V_path = {2 * math.pi * 3.0 / 0.6:.2f} s" in report
    assert "k_γ = 50 " in report
    # Table 7's γ travelled by Backstepping follows the same law: γ̇_d × 100 s
    assert timing_law(s["campaigns"]["wind"]["runs"]).gamma_after(100.0) == pytest.approx(100.0 * 0.5 / 3.0)
    assert f"γ̇_d × 100 s = {100.0 * 0.5 / 3.0:.2f}" in report


def test_the_papers_backstepping_effort_factor_comes_from_its_table(tmp_path):
    report = write_report(tmp_path, summary()).read_text()
    factor = PAPER_TABLE6["backstepping"]["computational_effort"] / PAPER_TABLE6["nlgl"]["computational_effort"]
    assert f"nothing in it is {factor:.0f} times the work of NLGL" in report
    assert "cost 5× more calls, as they run at 250 Hz against the geometric followers' 50 Hz" in report


def test_table6_findings_follow_the_numbers():
    s = summary()
    f = table6_findings(s["campaigns"]["steady"], s["campaigns"]["evidence"])
    assert f.others == ("nlgl", "carrot", "feedback-linearisation") and f.others_faster
    assert f.drag_reconciles_laps  # every drag lap within 1 % of the paper's
    assert f.paper_lap_off_law and f.drag_keeps_bs_lap
    assert f.closer == "far closer" and f.drag_distance_of_paper_order
    assert [(s.follower, s.best_m, s.smaller_oscillate, s.grows_above) for s in f.sweeps] == \
        [("nlgl", 0.59, True, True), ("carrot", 0.59, True, True)]
    assert f.ranking.distance[0] == "feedback-linearisation" and f.ranking.paper_distance[0] == "backstepping"
    # one drag lap 5 % off the paper's: the drag no longer "reconciles" them
    s["campaigns"]["evidence"]["groups"]["drag"]["nlgl"]["lap_time_s"] = 1.05 * PAPER_TABLE6["nlgl"]["lap_time_s"]
    f = table6_findings(s["campaigns"]["steady"], s["campaigns"]["evidence"])
    assert not f.drag_reconciles_laps


def test_wind_findings_follow_the_numbers():
    f = wind_findings(summary()["campaigns"]["wind"])
    assert f.fl.matches_prediction and f.fl.others_less and f.fl.stalls and f.fl.k31 == 0.0
    assert f.distance[-1] == "feedback-linearisation" and f.paper_distance[-1] == "feedback-linearisation"
    assert f.geometric_yaw_larger and not f.geometric_distance_similar


def test_a_short_sweep_is_described_as_flown(tmp_path):
    report = write_report(tmp_path, summary(x_values=[2.5, 3.5])).read_text()
    assert "Start at x ∈ {2.5, 3.5} m, y = 0, z = 3 m" in report
    assert "*Fig. 9 — initial x = 2.5 m*" in report
    assert "Distance against time from x = 2.5 m (log); dashed: 10 d_ss" in report
    full = write_report(tmp_path, summary()).read_text()
    assert "Start at x = 0.5k m (k = 1..12), y = 0, z = 3 m" in full
    assert "yaw 0° to 180° in 22.5° steps" in full


def test_the_wind_model_is_described_from_the_simulators():
    report_line = sweep_text([0.0, 22.5, 45.0], "deg", "yaw")
    assert report_line == "yaw 0° to 45° in 22.5° steps"
    assert pi_fraction(math.pi / 8) == "π/8" and pi_fraction(3 * math.pi / 8) == "3π/8"


def test_the_wind_section_quotes_the_model(tmp_path):
    report = write_report(tmp_path, summary()).read_text()
    assert "a force of uniform magnitude in [0, 1] N toward a uniform heading in [π/8, 3π/8] (north-east), both " \
           "redrawn every 10 s" in report


# --- one cell formatter -------------------------------------------------------------------------------
def test_one_cell_formatter():
    assert number(1.23456, ".2f") == "1.23" and number(None) == "–" and number(math.nan, ".2f", "-") == "-"
    assert number("text") == "–" and not is_number(math.inf) and is_number(3)
    assert [distance(v) for v in (1.5, 0.0168, 1.6e-3, 2.4e-5, None)] == \
        ["1.50 m", "1.68 cm", "1.60 mm", "24.00 µm", "–"]
    assert distance(0.0168, decimals=0) == "2 cm"
