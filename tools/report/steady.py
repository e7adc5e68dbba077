"""§1 of the report: Table 6 and the computational effort beside the paper's, Fig. 7, and where
they differ (``tools.report.table6``)."""

from __future__ import annotations

from tools.experiments.base import PATH_START, TANGENT_YAW_DEG
from tools.formatting import number
from tools.plots import label
from tools.report.common import figures, followers, get, ordinal, pair
from tools.report.table6 import render_table6, table6_findings

INTRO = ("Each follower starts in hover at the path start ({start}) m facing along the path (ψ = {yaw:g}°) and flies "
         "{duration:g} s; the **{lap} lap** is measured (lap k ends when the closest point on the path passes "
         "γ = 2πk).  Default plant (Table 5, no drag), Table 4 parameters, the consistent reading of every misprint.  "
         "Runs: `steady/runs/<follower>/`.")
EFFORT = ("**Computational effort** (last column), measured the paper's way: the follower's computation time per call "
          "divided by the time of one 1 ms step of the vehicle dynamics ({physics} µs, "
          "`tools.bench.physics_us_per_step`), normalised to 3D-NLGL = 1.  The per-call time comes from replaying the "
          "measured lap's states through a fresh follower in one process, the followers and the dynamics step timed in "
          "interleaved rounds (best of each), because in flight the calls share two cores with the simulator, the "
          "autopilot{others}.")


def point_text(p) -> str:
    return ", ".join(f"{v:g}" for v in p)


def other_stacks(jobs) -> str:
    """The stacks that flew beside each one."""
    if not isinstance(jobs, int) or jobs < 2:
        return ""
    return " and another stack" if jobs == 2 else f" and {jobs - 1} other stacks"


def steady_section(steady: dict, evidence: dict | None) -> list[str]:
    table = steady["table6"]
    fs = followers(table)
    lap = ordinal(steady.get("measured_lap", 2))
    lines = ["## 1. Steady state — Table 6, Fig. 7 (§5.2)", "",
             INTRO.format(start=point_text(PATH_START), yaw=TANGENT_YAW_DEG, duration=steady["duration_s"],
                          lap=lap), "",
             ("| follower | lap time (s) ours / paper | d̄ ours / paper | mean \\|e_ψ\\| (deg) ours / paper | "
              "mean ‖v‖ (m/s) ours / paper | comp. effort ours / paper |"),
             "|---|---|---|---|---|---|"]
    for f in fs:
        o, p = table[f]["ours"], table[f]["paper"] or {}
        lines.append(f"| {label(f)} | {pair(o, p, 'lap_time_s', '.2f')} | "
                     f"{pair(o, p, 'mean_distance_m')} | "
                     f"{pair(o, p, 'mean_abs_yaw_error_deg', '.2f')} | "
                     f"{pair(o, p, 'mean_speed_mps', '.4f')} | "
                     f"{pair(o, p, 'computational_effort', '.2f')} |")
    eff = steady.get("computational_effort", {})
    lines += ["", EFFORT.format(physics=number(eff.get("physics_us_per_step"), ".1f"),
                                others=other_stacks(steady.get("jobs"))), "",
              ("| follower | µs per call (replay) | µs per call (in flight) | rate (Hz) | µs per simulated s | "
               "÷ dynamics step | normalised (NLGL = 1) | paper |"), "|---|---|---|---|---|---|---|---|"]
    for f in fs:
        e = eff.get("followers", {}).get(f, {})
        lines.append(f"| {label(f)} | {number(e.get('us_per_call'), '.1f')} | "
                     f"{number(e.get('in_flight_us_per_call'), '.1f')} | {number(e.get('rate_hz'), 'g')} | "
                     f"{number(e.get('us_per_sim_s'), '.0f')} | {number(e.get('ratio_to_dynamics'), '.2f')} | "
                     f"{number(e.get('normalised'), '.2f')} | "
                     f"{number(get(table, f, 'paper', 'computational_effort'), '.2f')} |")
    lines.append("")
    figures(lines, "steady", steady.get("figures", []), {
        "fig07": "Fig. 7 — one steady lap of 3D-NLGL with the path (left) and its distance to the path (right)",
        "steady_distance": f"Distance to the path from the hover start; shaded: the measured ({lap}) lap",
        "table6": "Table 6, ours (solid) beside the paper's (hatched)"})
    lines += render_table6(table6_findings(steady, evidence))
    return lines
