"""§4 of the report: Table 7 and Fig. 14 beside the paper's, and where they differ: the claims are
computed from the wind campaign's results (``wind_findings``), then written out (``render_wind``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl.wind import PaperWind
from tools.experiments.base import GEOMETRIC
from tools.formatting import distance, number
from tools.plots import label
from tools.report.common import (
    SIMILAR_RATIO,
    TimingLaw,
    count_word,
    figures,
    followers,
    pair,
    pi_fraction,
    rank,
    ranking_text,
    run_params,
    sentence,
    similar,
    timing_law,
    within,
)

ORDER_FACTOR = 2.0  # "of the order of" the paper's: within this factor
FL = "feedback-linearisation"
SLOPES = ("radial_offset_per_wind_accel_s2", "speed_deficit_per_wind_accel_s")


@dataclass(frozen=True)
class FLGiveWay:
    """Why FL gives way (eq. 43 without the force in its model): predicted and fitted slopes."""

    predicted: dict  # ``fl_static_response``: slopes, stall headwind, V_path
    k31: float  # the arc position's gain: 0 in Table 4, nothing pulls the arc position back
    matches_prediction: bool  # both fitted slopes within SIMILAR_RATIO of the predicted ones
    others_less: bool  # every other follower's slopes are smaller
    stalls: bool  # the wind exceeds the stall headwind
    anywhere_of_paper_order: bool  # its distance to the whole path is of the paper's order
    defeated_on_both: bool  # the worst on both measures


@dataclass(frozen=True)
class WindFindings:
    ours: dict[str, dict]
    paper: dict[str, dict]
    distance: tuple[str, ...]  # rankings, best first
    anywhere: tuple[str, ...]
    paper_distance: tuple[str, ...]
    law: TimingLaw
    fl: FLGiveWay | None
    geometric: tuple[str, ...]  # those that flew
    geometric_of_paper_order: bool
    geometric_yaw_larger: bool | None  # than BS's, None without BS
    geometric_distance_similar: bool | None  # to BS's


def _flew(row: dict | None) -> bool:
    return bool(row) and "failure" not in row


def wind_findings(res: dict) -> WindFindings:
    table = res["table7"]
    fs = followers(table)
    ours = {f: table[f]["ours"] for f in fs}
    paper = {f: table[f]["paper"] or {} for f in fs}

    def by(rows: dict, key: str) -> tuple[str, ...]:
        return tuple(rank({f: r.get(key) for f, r in rows.items()}))

    d_rank, a_rank = by(ours, "mean_distance_m"), by(ours, "mean_distance_anywhere_m")
    geo = tuple(f for f in GEOMETRIC if _flew(ours.get(f)))
    bs = ours.get("backstepping") if _flew(ours.get("backstepping")) else None
    return WindFindings(
        ours, paper, d_rank, a_rank, by(paper, "mean_distance_m"), timing_law(res.get("runs", [])),
        _fl_give_way(res, ours, paper, d_rank, a_rank), geo,
        all(within(ours[f].get(k), paper[f].get(k), ORDER_FACTOR) for f in geo
            for k in ("mean_distance_m", "mean_abs_yaw_error_deg")),
        all((ours[f].get("mean_abs_yaw_error_deg") or 0) > (bs.get("mean_abs_yaw_error_deg") or 0) for f in geo)
        if bs else None,
        all(similar(ours[f]["mean_distance_m"], bs["mean_distance_m"]) for f in geo) if bs else None)


def _fl_give_way(res: dict, ours: dict, paper: dict, d_rank, a_rank) -> FLGiveWay | None:
    fl, pred = ours.get(FL), res.get("fl_static_response")
    if not (fl and pred and "failure" not in fl):
        return None
    others = [f for f in ours if f != FL and _flew(ours[f])]
    return FLGiveWay(
        pred, float(run_params(res.get("runs", []), FL)["k31"]),
        all(within(fl.get(k), pred.get(k), SIMILAR_RATIO) for k in SLOPES),
        all(abs(ours[f].get(k) or 0) < abs(fl.get(k) or 0) for f in others for k in SLOPES),
        (_max_force(res) or 0) > pred["stall_headwind_n"],
        within(fl.get("mean_distance_anywhere_m"), paper.get(FL, {}).get("mean_distance_m"), ORDER_FACTOR),
        list(d_rank[-1:]) == list(a_rank[-1:]) == [FL])


def _max_force(res: dict) -> float | None:
    return (res.get("wind") or {}).get("max_force_n")


# --- the text ------------------------------------------------------------------------------------
INTRO = ("{duration:g} s from hover at the path start in the paper's wind: a force of uniform magnitude in "
         "[0, {max:g}] N toward a uniform heading in [{lo}, {hi}]{compass}, both redrawn every {period:g} s, seed "
         "{seed} for every follower (mean force {mean_force} N, max {max_force} N).  Metrics over the whole run, "
         "distance and yaw error to the forward-only closest point as everywhere (the followers' own search); "
         "γ travelled is that point's progress.  The last two columns measure to the nearest point of the *whole* "
         "path instead.  Runs: `wind/runs/`.")
FL_TEXT = (
    "**Why Feedback Linearisation gives way.** FL computes its outputs' derivatives from the model (the Lie "
    "derivatives of eqs. 38–41, from thrust and attitude), so a force it does not model is invisible to ξ₁₃ and η₁₃, "
    "the modelled accelerations.  With the wind steady, the chains of eq. (43) settle where v = 0 with the true "
    "acceleration zero, i.e. ξ₁₃ = −F_r/m and η₁₃ = −F_t/m: a radial offset ξ₁₁ = −K₁₃ξ₁₃/K₁₁ ⇒ ρ − A ≈ "
    "(K₁₃/K₁₁)·F_r/m = {p_radial} s² × F_r/m, and a speed along the path η₁₂ = V_path + (K₃₃/K₃₂)·F_t/m = V_path + "
    "{p_speed} s × F_t/m (K₃₁ = {k31:g}{k31_note}).  Fitting the flown runs over the settled second half of every "
    "wind period (`wind_sensitivity`) gives FL {radial} s² and {speed} s, {match}; the others give way {less} "
    "({others}).  So any headwind above m·V_path·K₃₂/K₃₃ = {stall} N stops FL, and this wind reaches {max_force} N "
    "(the model up to {model_max:g} N){stalls} (its closest point did not advance for {stalled} s of the "
    "{duration:g}).  Measured to the forward-only closest point its distance then grows to metres; to the nearest "
    "point of the whole path it is {anywhere} on average, with {anywhere_yaw}° of yaw error — {order} the paper's "
    "{p_distance} and {p_yaw}°, whose FL also covered only γ = {p_gamma}; the paper may have measured to the whole "
    "path.  {defeated}the paper's \"does not have sufficient strength\" is this static sensitivity of a pure "
    "state-feedback linearisation without integral action.")
BS_TEXT = ("**Backstepping** travels γ = {gamma} (paper {p_gamma}): its timing law locks γ̇ to V_path/A whatever the "
           "wind (γ̇_d × {duration:g} s = {law:.2f}; errata 7, as its lap time in Table 6), and its error feedback on "
           "the measured state gives way {how} ({radial} s², {speed} s).")
GEO_TEXT = ("**The geometric followers** keep a distance and a yaw error {order} ({rows}): facing the VTP, they crab "
            "into the wind by whatever angle the cascade's velocity loop needs, so the wind shows in their yaw error "
            "much more than in their distance.")
GEO_QUOTE = ("  The paper's \"the yaw error of geometric algorithms is larger than the one of BS, while the path "
             "distance error is similar\" {verdict} (similar: within {ratio:g}×).")


def compass(lo: float, hi: float) -> str:
    """" (north-east)" for headings (from north toward east) within one quadrant."""
    names = ("north-east", "south-east", "south-west", "north-west")
    q = math.floor(lo / (math.pi / 2))
    return f" ({names[q % 4]})" if math.floor(hi / (math.pi / 2) - 1e-12) == q else ""


def wind_section(res: dict) -> list[str]:
    table = res["table7"]
    fs = followers(table)
    w = res.get("wind") or {}
    model = PaperWind(res["seed"])
    lo, hi = model.heading_range
    lines = ["## 4. Time-varying wind — Table 7, Fig. 14 (§5.4)", "",
             INTRO.format(duration=res["duration_s"], max=model.max_force, lo=pi_fraction(lo), hi=pi_fraction(hi),
                          compass=compass(lo, hi), period=model.period, seed=res["seed"],
                          mean_force=number(w.get("mean_force_n"), ".2f"),
                          max_force=number(w.get("max_force_n"), ".2f")),
             "",
             ("| follower | d̄ ours / paper | mean \\|e_ψ\\| (deg) ours / paper | mean ‖v‖ (m/s) ours / paper | "
              "γ travelled ours / paper | max d | d̄, whole path | \\|e_ψ\\|, whole path |"),
             "|---|---|---|---|---|---|---|---|"]
    for f in fs:
        o, p = table[f]["ours"], table[f]["paper"] or {}
        lines.append(f"| {label(f)} | {pair(o, p, 'mean_distance_m')} | "
                     f"{pair(o, p, 'mean_abs_yaw_error_deg', '.2f')} | "
                     f"{pair(o, p, 'mean_speed_mps', '.4f')} | "
                     f"{pair(o, p, 'gamma_travelled', '.2f')} | "
                     f"{distance(o.get('max_distance_m'))} | {distance(o.get('mean_distance_anywhere_m'))} | "
                     f"{number(o.get('mean_abs_yaw_error_anywhere_deg'), '.2f')} |")
    lines.append("")
    figures(lines, "wind", res.get("figures", []), {
        "fig14": ("Fig. 14 — wind magnitude and direction, and the distance to the path of each follower (log "
                  "scale; dashed: to the nearest point of the whole path)"),
        "wind_trajectories": f"The {count_word(len(fs))} trajectories in the wind",
        "table7": "Table 7, ours (solid) beside the paper's (hatched)"})
    return lines + render_wind(wind_findings(res), res)


def render_wind(f: WindFindings, res: dict) -> list[str]:
    d, a, pd = list(f.distance), list(f.anywhere), list(f.paper_distance)
    text = [(f"**Ordering.** Distance, best first — ours: {ranking_text(d)} (to the whole path: "
             f"{ranking_text(a)}); paper: {ranking_text(pd)}.")]
    if d[:1] == pd[:1]:
        text.append(f"{label(d[0])} handles the wind best, as in the paper.")
    if d[-1:] == pd[-1:]:
        text.append(f"{label(d[-1])} does worst, as in the paper.")
    lines = ["### Where Table 7 differs, and why", "", sentence(text), ""]
    if f.fl:
        lines += [_fl_text(f, res), ""]
    bs = f.ours.get("backstepping")
    if _flew(bs):
        lines += [BS_TEXT.format(gamma=number(bs.get("gamma_travelled"), ".2f"),
                                 p_gamma=number(f.paper.get("backstepping", {}).get("gamma_travelled"), ".2f"),
                                 duration=res["duration_s"], law=f.law.gamma_after(res["duration_s"]),
                                 how="little" if not f.fl or f.fl.others_less else "as much as FL",
                                 radial=number(bs.get(SLOPES[0]), ".2f"), speed=number(bs.get(SLOPES[1]), ".2f")), ""]
    if f.geometric:
        rows = ", ".join(
            f"{label(g)} {distance(f.ours[g].get('mean_distance_m'))} and "
            f"{number(f.ours[g].get('mean_abs_yaw_error_deg'), '.1f')}° against "
            f"{distance(f.paper[g].get('mean_distance_m'))} and "
            f"{number(f.paper[g].get('mean_abs_yaw_error_deg'), '.1f')}°"
            for g in f.geometric)
        text = GEO_TEXT.format(order="of the paper's order" if f.geometric_of_paper_order else "beside the paper's",
                               rows=rows)
        if f.geometric_yaw_larger is not None:
            holds = f.geometric_yaw_larger and f.geometric_distance_similar
            text += GEO_QUOTE.format(verdict="holds" if holds else "**does not hold**", ratio=SIMILAR_RATIO)
        lines += [text, ""]
    return lines


def _fl_text(f: WindFindings, res: dict) -> str:
    g, fl, pfl = f.fl, f.ours[FL], f.paper.get(FL, {})
    others = ", ".join(f"{label(o)} {number(f.ours[o].get(SLOPES[0]), '.2f')} s² and "
                       f"{number(f.ours[o].get(SLOPES[1]), '.2f')} s" for o in followers(f.ours)
                       if o != FL and _flew(f.ours[o]))
    return FL_TEXT.format(
        p_radial=number(g.predicted[SLOPES[0]], ".2f"), p_speed=number(g.predicted[SLOPES[1]], ".2f"), k31=g.k31,
        k31_note=": nothing pulls the arc position back" if g.k31 == 0 else "",
        radial=number(fl.get(SLOPES[0]), ".2f"), speed=number(fl.get(SLOPES[1]), ".2f"),
        match="close to the prediction" if g.matches_prediction else "not the prediction",
        less="far less" if g.others_less else "as much or more", others=others,
        stall=number(g.predicted["stall_headwind_n"], ".2f"), max_force=number(_max_force(res), ".2f"),
        model_max=PaperWind(res["seed"]).max_force,
        stalls=": FL stalls and is pushed backwards down the helix" if g.stalls else "",
        stalled=number(fl.get("gamma_stalled_s"), ".0f"), duration=res["duration_s"],
        anywhere=distance(fl.get("mean_distance_anywhere_m")),
        anywhere_yaw=number(fl.get("mean_abs_yaw_error_anywhere_deg"), ".2f"),
        order="of the order of" if g.anywhere_of_paper_order else "against",
        p_distance=distance(pfl.get("mean_distance_m")), p_yaw=number(pfl.get("mean_abs_yaw_error_deg"), ".2f"),
        p_gamma=number(pfl.get("gamma_travelled"), ".2f"),
        defeated="On both measures FL is the one the wind defeats: " if g.defeated_on_both else "")
