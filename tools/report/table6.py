"""Where Table 6 differs from the paper, and why: the claims are computed from the steady and
evidence campaigns' results and the paper's table (``table6_findings``), then written out from
short templates (``render_table6``), so the text stays true when the numbers change."""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

from tools.experiments.base import CONTROL_ORIENTED, GEOMETRIC
from tools.formatting import distance, number
from tools.metrics import PAPER_TABLE6
from tools.plots import label
from tools.report.common import (
    SIMILAR_RATIO,
    TimingLaw,
    among,
    followers,
    get,
    rank,
    ranking_text,
    run_params,
    sentence,
    similar,
    table4_lookahead,
    timing_law,
    within,
)

LAP_TIME_MATCH = 0.01  # "reconciles" the lap times: within 1 % of the paper's
DRAG_DISTANCE_FACTOR = 2.0  # the drag's distances are "of the paper's order": within this factor
FAR_FACTOR = 10.0  # "far closer": by more than this factor
LAP_OTHERS = (*GEOMETRIC, "feedback-linearisation")  # the followers whose lap is not set by a timing law


@dataclass(frozen=True)
class Rows:
    """Table 6's rows by follower: ours, the paper's and the evidence campaign's (empty without it)."""

    ours: dict[str, dict]
    paper: dict[str, dict]
    drag: dict[str, dict]
    printed: dict[str, dict]
    printed_drag: dict[str, dict]
    sweep: dict[str, dict[str, dict]]  # follower -> L or δ (m, as text) -> row
    drag_n: float | None


@dataclass(frozen=True)
class Sweep:
    """One geometric follower's L / δ sweep."""

    follower: str
    points: tuple[tuple[str, float | None, bool], ...]  # (value m as text, mean distance, oscillates)
    best_m: float | None  # the value of the least settled distance
    smaller_oscillate: bool  # every smaller value oscillates (and there is one)
    grows_above: bool  # the settled distance grows with the value above best_m


@dataclass(frozen=True)
class Ranking:
    """Best first."""

    distance: tuple[str, ...]
    yaw: tuple[str, ...]
    paper_distance: tuple[str, ...]
    paper_yaw: tuple[str, ...]
    drag_distance: tuple[str, ...] | None  # None unless every follower has a drag run
    closest_distance: tuple[str, ...] | None  # drag, and the printed readings where they move the yaw
    closest_yaw: tuple[str, ...] | None


@dataclass(frozen=True)
class Effort:
    normalised: dict[str, float | None]  # per call, NLGL = 1
    fl_of_paper_size: bool
    carrot_cheaper: bool  # by more than SIMILAR_RATIO
    bs_us_per_call: float | None
    paper_bs_factor: float  # the paper's BS effort over its NLGL's
    call_ratio: float | None  # BS calls per simulated second over NLGL's (their rates)
    rates_hz: tuple[float | None, float | None]  # BS, NLGL


@dataclass(frozen=True)
class Table6Findings:
    rows: Rows
    law: TimingLaw
    paper_lap_off_law: bool  # the paper's BS lap is not 2πA/V_path
    drag_keeps_bs_lap: bool
    others: tuple[str, ...]  # LAP_OTHERS with a lap time
    others_faster: bool  # all faster than the paper's without drag
    drag_reconciles_laps: bool
    control_oriented: tuple[str, ...]
    closer: str  # "far closer", "closer" or "no closer": the control-oriented distance against the paper's
    drag_distance_of_paper_order: bool
    geometric: tuple[str, ...]
    geometric_distance_m: float | None  # their mean distance, no drag
    sweeps: tuple[Sweep, ...]
    table4_lookahead_m: str  # L and δ of Table 4
    drag_keeps_crab: bool
    fl_yaw_reference: str
    ranking: Ranking
    effort: Effort | None  # None without NLGL's, the reference


def table6_findings(steady: dict, evidence: dict | None) -> Table6Findings:
    table, ev = steady["table6"], (evidence or {}).get("groups", {})
    ours = {f: v["ours"] for f, v in table.items()}
    paper = {f: v["paper"] or {} for f, v in table.items()}
    rows = Rows(ours, paper, ev.get("drag", {}), ev.get("printed", {}), ev.get("printed-drag", {}),
                ev.get("lookahead", {}), (evidence or {}).get("drag_n_per_mps"))
    law = timing_law(steady.get("runs", []))
    drag = rows.drag
    bs_lap = get(ours, "backstepping", "lap_time_s")
    others = tuple(f for f in LAP_OTHERS if f in ours and ours[f].get("lap_time_s"))
    ctrl, geo = tuple(among(CONTROL_ORIENTED, ours)), tuple(among(GEOMETRIC, ours))
    geo_d = [ours[f].get("mean_distance_m") for f in geo if ours[f].get("mean_distance_m") is not None]
    return Table6Findings(
        rows, law,
        paper_lap_off_law=not within(get(paper, "backstepping", "lap_time_s"), law.lap_s, 1.0 + LAP_TIME_MATCH),
        drag_keeps_bs_lap=within(get(drag, "backstepping", "lap_time_s"), bs_lap, 1.0 + LAP_TIME_MATCH),
        others=others,
        others_faster=all((ours[f]["lap_time_s"] or 0) < (paper[f].get("lap_time_s") or 0) for f in others),
        drag_reconciles_laps=all(within(drag[f].get("lap_time_s"), paper[f].get("lap_time_s"), 1.0 + LAP_TIME_MATCH)
                                 for f in others if f in drag),
        control_oriented=ctrl, closer=_closer(ours, paper, ctrl),
        drag_distance_of_paper_order=all(within(drag[f].get("mean_distance_m"), paper[f].get("mean_distance_m"),
                                                DRAG_DISTANCE_FACTOR) for f in ctrl if f in drag),
        geometric=geo, geometric_distance_m=sum(geo_d) / len(geo_d) if geo_d else None,
        sweeps=tuple(_sweep(f, rows.sweep[f]) for f in geo if rows.sweep.get(f)),
        table4_lookahead_m=table4_lookahead(),
        drag_keeps_crab=all(similar(get(drag, f, "mean_abs_yaw_error_deg"), ours[f].get("mean_abs_yaw_error_deg"))
                            for f in geo if f in drag),
        fl_yaw_reference=run_params(steady.get("runs", []), "feedback-linearisation")["yaw_rate_reference"],
        ranking=_ranking(rows), effort=_effort(table, steady.get("computational_effort", {})))


def _closer(ours: dict, paper: dict, ctrl: tuple[str, ...]) -> str:
    ratios = [(paper[f].get("mean_distance_m") or 0.0) / max(ours[f].get("mean_distance_m") or 0.0, 1e-12)
              for f in ctrl]
    if all(r > FAR_FACTOR for r in ratios):
        return "far closer"
    return "closer" if all(r > 1.0 for r in ratios) else "no closer"


def _sweep(follower: str, pts: dict[str, dict]) -> Sweep:
    points = tuple((k, v.get("mean_distance_m"), bool(v.get("unstable"))) for k, v in pts.items())
    settled = {float(k): d for k, d, unstable in points if not unstable and d is not None}
    if not settled:
        return Sweep(follower, points, None, False, False)
    best = min(settled, key=settled.get)
    values = sorted(settled)
    smaller = [unstable for k, _, unstable in points if float(k) < best]
    return Sweep(follower, points, best, bool(smaller) and all(smaller),
                 all(settled[a] < settled[b] for a, b in pairwise(values) if a >= best))


def _ranking(rows: Rows) -> Ranking:
    def by(source: dict, key: str) -> tuple[str, ...]:
        return tuple(rank({f: r.get(key) for f, r in source.items()}))

    closest = {f: rows.printed_drag.get(f) or rows.drag.get(f) for f in rows.ours
               if rows.printed_drag.get(f) or rows.drag.get(f)}
    full = bool(rows.drag) and len(closest) == len(rows.ours)
    return Ranking(by(rows.ours, "mean_distance_m"), by(rows.ours, "mean_abs_yaw_error_deg"),
                   by(rows.paper, "mean_distance_m"), by(rows.paper, "mean_abs_yaw_error_deg"),
                   by(rows.drag, "mean_distance_m") if full else None,
                   by(closest, "mean_distance_m") if full else None,
                   by(closest, "mean_abs_yaw_error_deg") if full else None)


def _effort(table: dict, effort: dict) -> Effort | None:
    e = effort.get("followers", {})
    if not e.get("nlgl"):
        return None
    norm = {f: v.get("normalised") for f, v in e.items()}
    fl_n = norm.get("feedback-linearisation")
    fl_p = get(table, "feedback-linearisation", "paper", "computational_effort")
    cc_n = norm.get("carrot")
    rates = (get(e, "backstepping", "rate_hz"), get(e, "nlgl", "rate_hz"))
    return Effort(norm, bool(fl_n and fl_p and similar(fl_n, fl_p)), bool(cc_n and cc_n < 1.0 / SIMILAR_RATIO),
                  get(e, "backstepping", "us_per_call"),
                  PAPER_TABLE6["backstepping"]["computational_effort"] / PAPER_TABLE6["nlgl"]["computational_effort"],
                  rates[0] / max(rates[1], 1e-9) if rates[0] is not None and rates[1] is not None else None, rates)


# --- the text ------------------------------------------------------------------------------------
BS_LAP = ("Backstepping laps in {ours} s against the paper's {paper} s: with k_γ = {k_gamma:g} the timing law of "
          "eq. (20) locks γ̇ to γ̇_d = V_path/A, so a lap takes 2πA/V_path = {law:.2f} s (errata 7); {verdict}.")
DRAG_LAPS = ("A small linear body drag of {drag_n:g} N per m/s on each body axis (evidence runs "
             "`evidence/runs/drag-<follower>/`, airframe `evidence/airframes/` = Table 5 with "
             "`[drag] linear_body_n_per_mps = [{drag_n}, {drag_n}, {drag_n}]`) {verb}: {laps}.  Quad-Sim as shipped "
             "has no drag although §5.1 says it models drag; the geometric followers' body-velocity loop (Table 3, no "
             "integral term) and FL's speed law then settle slightly below V_path.")
CTRL_DISTANCE = ("On the drag-free plant the control-oriented followers converge {closer} than the paper reports: "
                 "{rows}; both laws are derived from the very model they fly, and nothing disturbs it (errata 14).")
DRAG_ORDER = (" — within a factor of {factor:g} of the paper's, from a disturbance of the size that also fixes the "
              "lap times: the paper's millimetres are what an unmodelled drag leaves to a law without integral action.")
SWEEP = ("Chasing a point ahead on a curved path cuts the corner (the offset is toward the axis) by an amount that "
         "grows with the look-ahead, and too short a look-ahead makes the loop through the Table 3 cascade oscillate.  "
         "The sweep of L and δ (`evidence/runs/lookahead-*`, no drag) shows both — {points}.  So {verdicts}: Table 4's "
         "{table4} m is the tuning the paper describes (\"the value which procures the minimum distance MAE\"), and "
         "the remaining ≈ {cm} is the price of that guidance law, not of our plant.")
GEO_YAW = (": a constant crab angle, because the Table 3 body-velocity loop has no integral term and holding the "
           "turn needs a few degrees of sideslip (errata 15); drag changes it {how}")
BS_PRINTED = ", against the paper's {paper}° — the yaw PD of eq. (19) then fights a reversed feed-forward (errata 3)"
FL_PRINTED = ", against the paper's {paper}° (errata 11) — the paper's FL yaw error is this built-in bias"
BS_EFFORT = ("Backstepping's {norm} is the same closed-form Algorithm 1 (rotation matrices, the Fig. 3 filters, a "
             "sigmoid) at {us} µs per call; nothing in it is {factor:.0f} times the work of NLGL.  The paper warns "
             "that its implementations \"were not optimized\"; its factor belongs to that Simulink implementation, "
             "which we cannot reproduce, not to the algorithm.")
CALLS = ("Per simulated second the control-oriented followers cost {ratio}× more calls, as they run at {bs} Hz "
         "against the geometric followers' {geo} Hz (µs per simulated s above).")


def render_table6(f: Table6Findings) -> list[str]:
    lines = ["### Where Table 6 differs, and why", "", _laps(f), "", _distance(f), "", _yaw(f), "", _ordering(f), ""]
    if f.effort:
        lines += [_effort_text(f), ""]
    return lines


def _two(v) -> str:
    return number(v, ".2f")


def _laps(f: Table6Findings) -> str:
    ours, paper, drag = f.rows.ours, f.rows.paper, f.rows.drag
    text = ["**Lap time and speed.**"]
    bs = ours.get("backstepping", {})
    if bs.get("lap_time_s") is not None:
        text.append(BS_LAP.format(ours=_two(bs["lap_time_s"]), paper=_two(paper["backstepping"].get("lap_time_s")),
                                  k_gamma=f.law.k_gamma, law=f.law.lap_s,
                                  verdict="the paper's lap does not follow from its equations" if f.paper_lap_off_law
                                  else "so does the paper's"))
        if "backstepping" in drag:
            text.append(f"Drag {'does not change' if f.drag_keeps_bs_lap else 'changes'} this: with {f.rows.drag_n:g} "
                        f"N/(m/s) the BS lap is {_two(drag['backstepping'].get('lap_time_s'))} s.")
    if f.others:
        text.append(f"Without drag the other followers {'are faster than' if f.others_faster else 'compare with'} the "
                    "paper: " + ", ".join(
                        f"{label(o)} {_two(ours[o]['lap_time_s'])} s / {number(ours[o]['mean_speed_mps'], '.3f')} m/s "
                        f"(paper {_two(paper[o].get('lap_time_s'))} s / {number(paper[o].get('mean_speed_mps'), '.3f')}"
                        " m/s)" for o in f.others) + ".")
        if drag:
            verb = (f"reconciles them (within {LAP_TIME_MATCH:.0%}; errata 14)" if f.drag_reconciles_laps
                    else "moves them to (errata 14)")
            laps = ", ".join(f"{label(o)} {_two(drag[o].get('lap_time_s'))} s / "
                             f"{number(drag[o].get('mean_speed_mps'), '.4f')} m/s" for o in f.others if o in drag)
            text.append(DRAG_LAPS.format(drag_n=f.rows.drag_n, verb=verb, laps=laps))
        else:
            text.append("(Run `quadpath experiment evidence` for the drag runs.)")
    return sentence(text)


def _distance(f: Table6Findings) -> str:
    ours, paper, drag = f.rows.ours, f.rows.paper, f.rows.drag
    text = ["**Distance.**"]
    if f.control_oriented:
        text.append(CTRL_DISTANCE.format(closer=f.closer, rows=", ".join(
            f"{label(c)} {distance(ours[c].get('mean_distance_m'))} (paper {distance(paper[c].get('mean_distance_m'))})"
            for c in f.control_oriented)))
        if drag:
            order = DRAG_ORDER.format(factor=DRAG_DISTANCE_FACTOR) if f.drag_distance_of_paper_order else "."
            if f.drag_distance_of_paper_order and not f.drag_reconciles_laps:
                order = f" — within a factor of {DRAG_DISTANCE_FACTOR:g} of the paper's."
            text.append("With the drag they do not model, they settle at " + ", ".join(
                f"{label(c)} {distance(drag[c].get('mean_distance_m'))}" for c in f.control_oriented if c in drag)
                + order)
    if f.geometric:
        cm = distance(f.geometric_distance_m, decimals=0)
        text.append(f"The geometric followers' ≈ {cm} is structural: " + ", ".join(
            f"{label(g)} {distance(ours[g].get('mean_distance_m'))} "
            f"(paper {distance(paper[g].get('mean_distance_m'))}, "
            f"mean radial offset {distance(ours[g].get('mean_radial_offset_m'))}"
            + (" — inside the helix" if (ours[g].get("mean_radial_offset_m") or 0) < 0 else "")
            + (f", with drag {distance(drag[g].get('mean_distance_m'))}" if g in drag else "") + ")"
            for g in f.geometric) + ".")
        if f.rows.sweep:
            text.append(SWEEP.format(
                points="; ".join(f"{label(s.follower)}: " + ", ".join(
                    f"{k} m → {distance(d)}" + (" (oscillates, never settles)" if unstable else "")
                    for k, d, unstable in s.points) for s in f.sweeps),
                verdicts="; ".join(
                    f"for {label(s.follower)} the least settled distance is at {s.best_m:g} m"
                    + (", every smaller value oscillates" if s.smaller_oscillate else "")
                    + (" and the distance grows with the parameter above it" if s.grows_above else "")
                    for s in f.sweeps if s.best_m is not None),
                table4=f.table4_lookahead_m, cm=cm))
    return sentence(text)


def _yaw(f: Table6Findings) -> str:
    ours, paper, drag = f.rows.ours, f.rows.paper, f.rows.drag
    printed, printed_drag = f.rows.printed, f.rows.printed_drag
    text = ["**Yaw error.**"]
    if f.geometric:
        dragged = [g for g in f.geometric if g in drag]
        text.append(" and ".join(
            f"{label(g)} has a mean |e_ψ| of {_two(ours[g].get('mean_abs_yaw_error_deg'))}° with a signed mean of "
            f"{_two(ours[g].get('mean_yaw_error_deg'))}° (paper {_two(paper[g].get('mean_abs_yaw_error_deg'))}°)"
            for g in f.geometric) + GEO_YAW.format(how="little" if f.drag_keeps_crab else "noticeably")
            + (" (" + ", ".join(f"{label(g)} {_two(drag[g].get('mean_abs_yaw_error_deg'))}°" for g in dragged) + ")"
               if dragged else "") + ".")

    def yaw(rows: dict, c: str) -> str:
        return _two(rows[c].get("mean_abs_yaw_error_deg"))

    if "backstepping" in ours:
        t = f"Backstepping: {yaw(ours, 'backstepping')}° with the consistent ω_d = vee(R_dᵀṘ_d)"
        if "backstepping" in printed:
            t += (f"; with line 17's printed vee it is {yaw(printed, 'backstepping')}°"
                  + (f" ({yaw(printed_drag, 'backstepping')}° with drag)" if "backstepping" in printed_drag else "")
                  + BS_PRINTED.format(paper=yaw(paper, "backstepping")))
        text.append(t + ".")
    fl = "feedback-linearisation"
    if fl in ours:
        t = (f"Feedback Linearisation: {yaw(ours, fl)}° regulating η₂₂ to the path's turn rate (our default, "
             f"`yaw_rate_reference = \"{f.fl_yaw_reference}\"`)")
        if fl in printed:
            t += (f"; as printed (η₂₂ → 0) the yaw settles at −K₄₂γ̇/K₄₁: {yaw(printed, fl)}°"
                  + (f", {yaw(printed_drag, fl)}° with drag" if fl in printed_drag else "")
                  + FL_PRINTED.format(paper=yaw(paper, fl)))
        text.append(t + ".")
    return sentence(text)


def _ordering(f: Table6Findings) -> str:
    r = f.ranking
    d, y, pd, py = (list(v) for v in (r.distance, r.yaw, r.paper_distance, r.paper_yaw))
    text = [f"**Ordering.** Distance, best first — ours: {ranking_text(d)}; paper: {ranking_text(pd)}.",
            f"Yaw — ours: {ranking_text(y)}; paper: {ranking_text(py)}."]
    if d[:1] != pd[:1] or y[:1] != py[:1]:
        best = (f"{label(d[0])} is best in both" if d[0] == y[0] else
                f"{label(d[0])} is best in distance, {label(y[0])} in yaw")
        text.append("On the drag-free plant with the consistent readings the paper's \"BS best in distance and yaw\" "
                    f"does not hold: {best}.")
    if r.drag_distance is not None:
        dd, cd, cy = list(r.drag_distance), list(r.closest_distance), list(r.closest_yaw)
        text.append(f"With the drag, distance: {ranking_text(dd)}" + (" — the paper's order" if dd == pd else "")
                    + ".  With the drag and the printed readings of errata 3 and 11 (the paper's plant and equations "
                    f"as far as we can tell; evidence section): distance {ranking_text(cd)}"
                    + (" (the paper's)" if cd == pd else "") + f", yaw {ranking_text(cy)}"
                    + (" (the paper's)" if cy == py else "") + ".")
        if cd[:1] == pd[:1] and cy[:1] == py[:1]:
            text.append("So the paper's ranking is reproduced by its plant and its printed equations"
                        + ("; with our consistent readings FL, an exact inversion with its yaw bias removed, would "
                           "lead instead." if d[:1] == ["feedback-linearisation"] else "."))
    return sentence(text)


def _effort_text(f: Table6Findings) -> str:
    e = f.effort

    def norm(c: str) -> str:
        return _two(e.normalised.get(c))

    text = ["**Computational effort.** Ours, per call: " + ", ".join(f"{label(c)} {norm(c)}" for c in
                                                                    followers(e.normalised))
            + "; paper: " + ", ".join(f"{label(c)} {PAPER_TABLE6[c]['computational_effort']:g}" for c in PAPER_TABLE6)
            + "."]
    if e.fl_of_paper_size:
        text.append(f"FL's ratio ({norm('feedback-linearisation')}) is of the paper's size: a 4×4 solve and "
                    "generated Lie-derivative code, a little more than a closest-point search.")
    if e.carrot_cheaper:
        text.append(f"Carrot-Chasing ({norm('carrot')}) is cheaper than NLGL here, where the paper has them equal: "
                    "on the helix its carrot is closed-form (arc length ∝ γ, `Helix.gamma_after_arc`), while "
                    "NLGL's VTP needs a search for the sphere crossing (`Helix.first_at_distance`, a bisection).")
    if "backstepping" in e.normalised:
        text.append(BS_EFFORT.format(norm=norm("backstepping"), us=number(e.bs_us_per_call, ".0f"),
                                     factor=e.paper_bs_factor))
        text.append(CALLS.format(ratio=number(e.call_ratio, ".0f"), bs=number(e.rates_hz[0], "g"),
                                 geo=number(e.rates_hz[1], "g")))
    return sentence(text)
