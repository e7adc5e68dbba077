"""**evidence**: the runs behind the report's explanations of where we differ from the paper — a
small linear body drag (paper-errata.md item 14), the printed readings of the misprints that move
the yaw (items 3 and 11) and a sweep of the geometric followers' L / δ.  Steady-state runs, measured
as the steady campaign's (the second lap)."""

from __future__ import annotations

import re
from pathlib import Path

from guidance.followers import follower_params
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, airframe_path, load_airframe
from tools.experiments.base import PATH_START, TANGENT_YAW_DEG, Campaign, hover_spec
from tools.experiments.steady import (
    STEADY_DURATION_S,
    STEADY_LAPS,
    lap_figure,
    mean_radial_offset,
    steady_row,
)
from tools.metrics import PAPER_TABLE6
from tools.runner import Job, RunOutcome

DRAG_N_PER_MPS = 0.07  # item 14: "of the order of 0.07 N per m/s", on each body axis
LOOKAHEAD_SWEEP_M = (0.5, 0.7, 0.85, 1.0)  # L (NLGL) and δ (CC) besides Table 4's 0.59
LOOKAHEAD_PARAM = {"nlgl": "lookahead_m", "carrot": "carrot_arc_m"}
PRINTED_VARIANTS = {  # misprints whose printed reading moves the steady yaw error (items 3 and 11)
    "backstepping": {"omega_vee": "printed"},
    "feedback-linearisation": {"yaw_rate_reference": "printed"},
}


def evidence_row(outcome: RunOutcome) -> dict:
    """``steady_row``; for a run that flew, but not two laps (a loop that oscillates instead of settling),
    the same metrics over the second half of the run, flagged ``unstable``."""
    row = steady_row(outcome)
    if "failure" not in row or not outcome.ok:
        return row
    tr = outcome.track
    half = len(tr) // 2
    row = tr.segment(half, len(tr))
    row["mean_radial_offset_m"] = mean_radial_offset(tr, half, len(tr))
    row.update(unstable=True, laps_completed=len(tr.laps(tr.path.lap_gamma, STEADY_LAPS)), lap_time_s=None)
    return row


def drag_airframe(out: Path, drag: float) -> Path:
    """A copy of the default airframe file with a linear body drag on each axis (paper-errata item 14)."""
    text = airframe_path(DEFAULT_AIRFRAME).read_text()
    text, n_drag = re.subn(r"^linear_body_n_per_mps\s*=.*$", f"linear_body_n_per_mps = [{drag}, {drag}, {drag}]",
                           text, count=1, flags=re.MULTILINE)
    text, n_name = re.subn(r'^name\s*=.*$', f'name = "{DEFAULT_AIRFRAME}-drag-{drag:g}"', text, count=1,
                           flags=re.MULTILINE)
    if n_drag != 1 or n_name != 1:
        raise RuntimeError(f"cannot find the drag and name lines of the {DEFAULT_AIRFRAME} airframe file")
    path = out / "airframes" / f"{DEFAULT_AIRFRAME}-drag-{drag:g}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    if load_airframe(path).linear_drag != (drag, drag, drag):
        raise RuntimeError(f"{path}: the drag did not take")
    return path


class EvidenceCampaign(Campaign):
    """Steady-state runs that test the explanations of errata items 3, 7, 11, 14 and 15."""

    name = "evidence"
    title = "Evidence: drag, printed misprints, L/δ sweep (steady state, second lap)"
    needs_steady = True

    def jobs(self, ctx, out):
        drag = str(drag_airframe(out, DRAG_N_PER_MPS))
        jobs = []

        def add(group, f, condition, value=None, params=None, airframe=DEFAULT_AIRFRAME):
            tag = f"{group}-{f}" + (f"-{value:g}" if value is not None else "")
            jobs.append(Job(self.name, f, condition, value,
                            hover_spec(tag, f, PATH_START, TANGENT_YAW_DEG, STEADY_DURATION_S, params),
                            out / "runs" / tag, airframe, group))

        for f in ctx.followers:
            add("drag", f, f"drag {DRAG_N_PER_MPS:g} N/(m/s)", airframe=drag)
        for f, params in PRINTED_VARIANTS.items():
            if f in ctx.followers:
                label = ", ".join(f"{k}={v}" for k, v in params.items())
                add("printed", f, label, params=params)
                add("printed-drag", f, label + " + drag", params=params, airframe=drag)
        for f, key in LOOKAHEAD_PARAM.items():
            if f in ctx.followers:
                for value in LOOKAHEAD_SWEEP_M:
                    add("lookahead", f, f"{key} = {value:g} m", value, {key: value})
        return jobs

    def key_figure(self, ctx, outcome):
        row = evidence_row(outcome)
        if row.get("unstable"):
            return f"{row['laps_completed']} lap(s) only, d {row['mean_distance_m']:.2g} m"
        return lap_figure(row)

    def analyse(self, ctx, out, outcomes, runs):
        from tools import plots  # matplotlib only when a campaign draws

        baseline = {f: v["ours"] for f, v in ctx.results.get("steady", {}).get("table6", {}).items()}
        keys = ("lap_time_s", "mean_distance_m", "mean_abs_yaw_error_deg", "mean_yaw_error_deg", "mean_speed_mps",
                "max_distance_m", "mean_radial_offset_m")
        groups: dict[str, dict] = {}
        for run, o in zip(runs, outcomes):
            row = evidence_row(o)
            run["steady"] = row
            summary = {k: row.get(k) for k in keys + ("unstable", "laps_completed")} if "failure" not in row \
                else {"failure": row["failure"]}
            if o.job.group == "lookahead":
                groups.setdefault("lookahead", {}).setdefault(o.job.follower, {})[f"{o.job.value:g}"] = summary
            else:
                groups.setdefault(o.job.group, {})[o.job.follower] = summary
        sweep = groups.get("lookahead", {})
        for f, key in LOOKAHEAD_PARAM.items():
            if f in sweep and f in baseline:  # Table 4's value is the steady campaign's run
                table4 = follower_params(f)[key]
                sweep[f][f"{table4:g}"] = {k: baseline[f].get(k) for k in keys}
                sweep[f] = dict(sorted(sweep[f].items(), key=lambda kv: float(kv[0])))
        figures = []
        if "drag" in groups:
            figures.append(plots.drag_evidence(out / "evidence_drag.png", baseline, groups["drag"],
                                               PAPER_TABLE6, DRAG_N_PER_MPS, groups.get("printed-drag")))
        if sweep:
            figures.append(plots.lookahead_sweep(out / "evidence_lookahead.png", sweep, PAPER_TABLE6,
                                                 {f: follower_params(f)[k] for f, k in LOOKAHEAD_PARAM.items()}))
        return {"drag_n_per_mps": DRAG_N_PER_MPS, "groups": groups, "baseline": baseline,
                "printed_variants": PRINTED_VARIANTS, "figures": [p.name for p in figures if p]}
