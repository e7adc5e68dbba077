"""§2-3 of the report: the transient campaigns' indicators (eqs. 47-50), Figs 8-13, and the paper's
reading of its figures (§5.5) checked on ours: ``transient_findings`` computes the claims,
``transient_section`` writes them out."""

from __future__ import annotations

import re
from dataclasses import dataclass
from itertools import pairwise

from tools.experiments.base import (
    CONTROL_ORIENTED,
    GEOMETRIC,
    PATH_START,
    TANGENT_YAW_DEG,
)
from tools.experiments.transient import START_KICK_S
from tools.formatting import MISSING, distance, number
from tools.plots import label
from tools.report.common import (
    SIMILAR_RATIO,
    VERDICT,
    among,
    figures,
    followers,
    rank,
    seconds_phrase,
    sentence,
    short,
    similar,
    timing_law,
)

LAP_ROUNDING = -1  # "a lap is ≈ 40 s": the nominal lap to the nearest 10 s


@dataclass(frozen=True)
class Sweep:
    """How the report names a transient campaign and its initial condition."""

    number: str  # section number
    title: str
    quantity: str  # table column
    unit: str

    def phrase(self, value: float) -> str:
        """An initial condition as the text says it: "x = 0.5 m", "yaw 0°"."""
        return f"x = {value:g} m" if self.unit == "m" else f"yaw {value:g}°"


SWEEPS = {"transient-x": Sweep("2", "initial x", "x0", "m"), "transient-yaw": Sweep("3", "initial yaw", "yaw0", "deg")}


@dataclass(frozen=True)
class Claim:
    """One of the paper's statements, checked: ``holds`` None when it cannot be decided."""

    statement: str
    holds: bool | None
    evidence: str


@dataclass(frozen=True)
class TransientFindings:
    own: tuple[Claim, ...]  # with our d_ss
    paper: tuple[Claim, ...]  # with the paper's
    unconverged: dict[str, tuple[int, int]]  # follower -> (runs not converged, runs), our d_ss
    first_effort: dict[str, float | None]  # eq. (49) over the first START_KICK_S of a run, mean over runs
    rest_effort: dict[str, float | None]  # ... and over the rest of the convergence period
    kick_leader: str | None  # the follower with the largest first-second effort, if control-oriented
    ctrl_calmer: bool  # after it the control-oriented move the motors less than the geometric


def _mean(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def _mean_indicator(entries: list, key: str) -> float | None:
    return _mean([e[key] for e in entries if e and e.get("converged")])


def claims(name: str, table: dict, which: str) -> tuple[Claim, ...]:
    """The paper's statements about Fig. 8 / Fig. 11 (§5.5), each checked on our indicators."""
    mean = {key: {f: _mean_indicator(table[f][which], key) for f in table}
            for key in ("t_conv_s", "d_int_m_s", "c_eff_pct_per_s", "gamma_conv_rad")}
    t, d, c, g = mean["t_conv_s"], mean["d_int_m_s"], mean["c_eff_pct_per_s"], mean["gamma_conv_rad"]

    def have(*fs):
        return all(f in table for f in fs)

    def more(a, b) -> bool | None:
        return None if a is None or b is None else a > b

    def fmt(m, f, spec=".3g"):
        return number(m.get(f), spec)

    out = []
    if name == "transient-x":
        if have("nlgl") and len(t) > 1:
            out.append(Claim("3D-NLGL converges slowest", rank(t)[-1:] == ["nlgl"],
                             ", ".join(f"{label(f)} {fmt(t, f, '.1f')} s" for f in followers(table))))
        if have("nlgl", "carrot"):
            out.append(Claim("Carrot-Chasing oscillates less than NLGL (smaller d_int)", more(d["nlgl"], d["carrot"]),
                             f"d_int NLGL {fmt(d, 'nlgl')} m s, CC {fmt(d, 'carrot')} m s"))
        if have(*CONTROL_ORIENTED):
            out.append(Claim(f"BS and FL converge in similar times (within {SIMILAR_RATIO:g}×)",
                             similar(t["backstepping"], t["feedback-linearisation"]),
                             f"BS {fmt(t, 'backstepping', '.1f')} s, FL {fmt(t, 'feedback-linearisation', '.1f')} s"))
            out.append(Claim("FL converges further along the path than BS",
                             more(g["feedback-linearisation"], g["backstepping"]),
                             f"γ_conv BS {fmt(g, 'backstepping', '.2f')}, "
                             f"FL {fmt(g, 'feedback-linearisation', '.2f')}"))
    elif have(*GEOMETRIC):
        out.append(Claim(f"NLGL and CC converge in similar times (within {SIMILAR_RATIO:g}×)",
                         similar(t["nlgl"], t["carrot"]),
                         f"NLGL {fmt(t, 'nlgl', '.1f')} s, CC {fmt(t, 'carrot', '.1f')} s"))
    ctrl, geo = among(CONTROL_ORIENTED, table), among(GEOMETRIC, table)
    if ctrl and geo:
        known = all(t[f] is not None for f in ctrl + geo)
        out.append(Claim("the control-oriented followers converge faster than the geometric ones",
                         all(more(t[gf], t[cf]) for cf in ctrl for gf in geo) if known else None,
                         ", ".join(f"{label(f)} {fmt(t, f, '.1f')} s" for f in ctrl + geo)))
        known = all(c[f] is not None for f in ctrl + geo)
        out.append(Claim("the control-oriented followers spend more control effort than the geometric ones",
                         all(more(c[cf], c[gf]) for cf in ctrl for gf in geo) if known else None,
                         ", ".join(f"{label(f)} {fmt(c, f)} %/s" for f in ctrl + geo)))
    return tuple(out)


def transient_findings(name: str, table: dict, runs: list[dict]) -> TransientFindings:
    fs = followers(table)

    def split_mean(f, key):
        return _mean([r["c_eff_split_pct_per_s"].get(key) for r in runs
                      if r["follower"] == f and r.get("c_eff_split_pct_per_s")])

    first = {f: split_mean(f, "first_s") for f in fs}
    rest = {f: split_mean(f, "rest_of_convergence") for f in fs}
    ctrl, geo = among(CONTROL_ORIENTED, fs), among(GEOMETRIC, fs)
    kick = rank(first, low_is_best=False)
    return TransientFindings(
        claims(name, table, "own_d_ss"), claims(name, table, "paper_d_ss"),
        {f: (sum(1 for e in table[f]["own_d_ss"] if not (e and e.get("converged"))), len(table[f]["own_d_ss"]))
         for f in fs},
        first, rest, kick[0] if kick and kick[0] in ctrl else None,
        bool(ctrl and geo and all(rest[c] is not None and rest[g] is not None and rest[c] < rest[g]
                                  for c in ctrl for g in geo)))


# --- the text ------------------------------------------------------------------------------------
START_X = ("Start at {x}, y = 0, z = {z:g} m, in hover, zero rates; yaw {yaw:g}° for BS and FL, facing the VTP for "
           "NLGL and CC (ψ_ref of the follower's own first update from that state).")
START_YAW = "Start at the path start ({start}) m in hover, {yaw}."
INDICATORS = ("Each run lasts {duration:g} s of simulated time (a lap is ≈ {lap:g} s; the geometric followers' "
              "oscillation needs more to settle below {cf:g} d_ss).  Indicators (eqs. 47–50): t_conv is the first time "
              "after which d < {cf:g}·d_ss for the rest of the run, with at least {tail:g} s of run left (a crossing "
              "in the last seconds proves nothing); d_int = ∫ d dt over [0, t_conv] (trapezoids); **c_eff = mean of "
              "(Σ|du_mi/dt|)/4 over the convergence period [0, t_conv]**, as the paper's Fig. 8 (finite "
              "differences of the 250 Hz motor commands in %); γ_conv = γ(t_conv) in rad, i.e. the arc travelled in "
              "units of the radius A.  Runs: `{name}/runs/`, series: `{name}/series/`.")
D_SS = "d_ss is each follower's steady-state mean distance from our steady campaign.  {tiny}"
TINY_D_SS = ("Ours are µm for {who} (see Table 6), so their {cf:g}·d_ss criterion measures the exponential tail of the "
             "approach; the second set of indicators uses the paper's d_ss (Table 6) for comparison:")
PAPER_D_SS = "The second set of indicators uses the paper's d_ss (Table 6) for comparison:"


def sweep_text(values: list[float], unit: str, symbol: str) -> str:
    """The initial conditions flown, as the paper states an even sweep: "x = 0.5k m (k = 1..12)",
    "yaw 0° to 180° in 22.5° steps"; any other as a set, "x ∈ {2.5, 3.5} m"."""
    u = "°" if unit == "deg" else f" {unit}"
    if len(values) > 2:
        step = values[1] - values[0]
        even = step > 0 and all(abs(b - a - step) < 1e-9 for a, b in pairwise(values))
        if even and unit == "m" and abs(values[0] / step - round(values[0] / step)) < 1e-9:
            k0 = round(values[0] / step)
            return f"{symbol} = {step:g}k{u} (k = {k0}..{k0 + len(values) - 1})"
        if even:
            return f"{symbol} {values[0]:g}{u} to {values[-1]:g}{u} in {step:g}{u} steps"
    return f"{symbol} ∈ {{{', '.join(f'{v:g}' for v in values)}}}{u}"


def _captions(name: str, sweep: Sweep, files: list[str], cf: float) -> dict[str, str]:
    """Each figure's caption, from its file name (the figures of the initial conditions flown)."""
    out = {}
    for file in files:
        if m := re.match(r"fig(\d+)_indicators_paper", file):
            out[file] = f"Fig. {int(m[1])} with the paper's d_ss (Table 6)"
        elif m := re.match(r"fig(\d+)_indicators", file):
            out[file] = (f"Fig. {int(m[1])} — t_conv, d_int, c_eff, γ_conv against the initial {sweep.quantity}, "
                         "d_ss from our steady campaign")
        elif m := re.match(rf"fig(\d+)_{re.escape(name)}_(.+)_3d\.png$", file):
            out[file] = f"Fig. {int(m[1])} — initial {sweep.phrase(float(m[2]))}"
        elif m := re.match(rf"{re.escape(name)}_(.+)_distance\.png$", file):
            out[file] = f"Distance against time from {sweep.phrase(float(m[1]))} (log); dashed: {cf:g} d_ss"
    return out


def transient_section(name: str, res: dict) -> list[str]:
    sweep = SWEEPS[name]
    table = res["table"]
    fs = followers(table)
    d_own, d_paper = res.get("d_ss_own_m", {}), res.get("d_ss_paper_m", {})
    cf = res["convergence_factor"]
    values = table[fs[0]]["values"] if fs else []
    if name == "transient-x":
        start = START_X.format(x=sweep_text(values, "m", "x"), z=PATH_START[2], yaw=TANGENT_YAW_DEG)
    else:
        start = START_YAW.format(start=", ".join(f"{v:g}" for v in PATH_START),
                                 yaw=sweep_text(values, "deg", "yaw"))
    tiny = [f for f in among(CONTROL_ORIENTED, d_own) if distance(d_own[f]).endswith("µm")]
    lines = [f"## {sweep.number}. Transient regime, {sweep.title} (§5.3)", "", start, "",
             INDICATORS.format(duration=res["duration_s"], lap=round(timing_law(res.get("runs", [])).lap_s,
                                                                     LAP_ROUNDING),
                               cf=cf, tail=res["min_converged_tail_s"], name=name), "",
             D_SS.format(tiny=TINY_D_SS.format(who=" and ".join(short(f) for f in tiny), cf=cf) if tiny
                         else PAPER_D_SS),
             "",
             f"| follower | d_ss ours | {cf:g}·d_ss ours | d_ss paper | {cf:g}·d_ss paper |", "|---|---|---|---|---|"]
    for f in fs:
        lines.append(f"| {label(f)} | {distance(d_own.get(f))} | "
                     f"{distance(cf * d_own[f]) if f in d_own else MISSING} | "
                     f"{distance(d_paper.get(f))} | {distance(cf * d_paper[f]) if f in d_paper else MISSING} |")
    for which, head in (("own_d_ss", "our d_ss"), ("paper_d_ss", "the paper's d_ss")):
        lines += ["", f"t_conv (s) / γ_conv (rad) with {head} ({MISSING} : not converged within the run):", "",
                  f"| {sweep.quantity} ({sweep.unit}) | " + " | ".join(label(f) for f in fs) + " |",
                  "|---|" + "---|" * len(fs)]
        for i, v in enumerate(values):
            cells = []
            for f in fs:
                ind = table[f][which][i] if i < len(table[f][which]) else None
                cells.append(f"{number(ind['t_conv_s'], '.2f')} / {number(ind['gamma_conv_rad'], '.2f')}"
                             if ind and ind.get("converged") else MISSING)
            lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
    lines.append("")
    figures(lines, name, res.get("figures", []), _captions(name, sweep, res.get("figures", []), cf))
    lines += render_transient(transient_findings(name, table, res.get("runs", [])), fs, bool(res.get("runs")))
    return lines


def render_transient(f: TransientFindings, fs: list[str], have_runs: bool) -> list[str]:
    lines = ["### The paper's reading of the figure, checked", "",
             "Means over the initial conditions of the converged runs; c_eff over the convergence period.", "",
             "| the paper says (§5.5) | with our d_ss | with the paper's d_ss |", "|---|---|---|"]
    for ours, theirs in zip(f.own, f.paper):
        lines.append(f"| {ours.statement} | {VERDICT[ours.holds]}: {ours.evidence} | "
                     f"{VERDICT[theirs.holds]}: {theirs.evidence} |")
    lines += ["", "Runs that never converged within the run (our d_ss): " + ", ".join(
        f"{label(c)} {n}/{total}" for c, (n, total) in f.unconverged.items()) + ".", ""]
    if have_runs:
        kick = seconds_phrase(START_KICK_S)
        text = [f"**Where the control effort goes.** Eq. (49) averaged over the first {kick} of each run and over "
                "the rest of its convergence period (our d_ss): " + ", ".join(
                    f"{label(c)} {number(f.first_effort[c])} %/s then {number(f.rest_effort[c])} %/s"
                    for c in fs) + "."]
        if f.kick_leader:
            text.append(f"The largest effort is {label(f.kick_leader)}'s first {kick}: the control-oriented followers "
                        "replace the hover command by their own thrust and torques at the first tick.")
        if f.ctrl_calmer:
            text.append("After it they move the motors less than the geometric followers, which go through the "
                        "Table 3 cascade and keep the motors busy while they oscillate about the path.")
        text.append(f"Over a short convergence period the first {kick} dominates c_eff — the paper's caution about "
                    "reading c_eff where some followers converge in a few steps.")
        lines += [sentence(text), ""]
    return lines
