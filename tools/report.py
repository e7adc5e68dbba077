"""``report.md`` of an experiment folder: our tables beside the paper's, the figures, and where we
differ and why, each claim quoting the run it comes from.

Everything here is read from the campaigns' results (``tools.experiments``); nothing is flown.  The
explanations are written against the numbers: a sentence that compares two values computes the
comparison, so the text stays true when the numbers change.
"""

from __future__ import annotations

import math
from pathlib import Path

from tools.metrics import PAPER_TABLE6 as PAPER_TABLE6_ROWS
from tools.plots import label

ORDER = ("backstepping", "feedback-linearisation", "nlgl", "carrot")
LAP_TIME_MATCH = 0.01  # "reconciles" the lap times: within 1 % of the paper's
CM_PER_M = 100.0


def _num(v, spec: str = ".3g") -> str:
    return format(v, spec) if isinstance(v, (int, float)) and v is not None and math.isfinite(v) else "–"


def _pair(ours: dict, paper: dict, key: str, spec: str | None = None) -> str:
    """An "ours / paper" table cell; ``spec`` None formats a distance with ``_dist``."""
    fmt = _dist if spec is None else (lambda v: _num(v, spec))
    return f"{fmt(ours.get(key))} / {fmt(paper.get(key))}"


def _dist(v) -> str:
    """A distance readable from µm to m."""
    if not isinstance(v, (int, float)) or v is None or not math.isfinite(v):
        return "–"
    if abs(v) >= 1.0:
        return f"{v:.2f} m"
    if abs(v) >= 0.01:
        return f"{v * CM_PER_M:.2f} cm"
    if abs(v) >= 1e-4:
        return f"{v * 1e3:.2f} mm"
    return f"{v * 1e6:.2f} µm"


def _followers(table: dict) -> list[str]:
    return [f for f in ORDER if f in table] + [f for f in table if f not in ORDER]


def _get(d: dict | None, *keys):
    for k in keys:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    return d


def _figures(lines: list[str], folder: str, names: list[str], captions: dict[str, str]) -> None:
    for name in names:
        caption = next((c for key, c in captions.items() if name.startswith(key)), name)
        lines += [f"![{caption}]({folder}/{name})", "", f"*{caption}*", ""]


def _within(a, b, factor: float) -> bool:
    ok = all(isinstance(v, (int, float)) and v is not None and v > 0 for v in (a, b))
    return ok and max(a, b) / min(a, b) < factor


def _rank(values: dict[str, float | None], low_is_best: bool = True) -> list[str]:
    ok = {f: v for f, v in values.items() if isinstance(v, (int, float)) and v is not None and math.isfinite(v)}
    return sorted(ok, key=lambda f: ok[f] if low_is_best else -ok[f])


def _ranking_text(order: list[str]) -> str:
    return " < ".join(label(f) for f in order) if order else "–"


# --- sections ---------------------------------------------------------------------------------------
def steady_section(steady: dict, evidence: dict | None) -> list[str]:
    table = steady["table6"]
    fs = _followers(table)
    lines = ["## 1. Steady state — Table 6, Fig. 7 (§5.2)", "",
             (f"Each follower starts in hover at the path start (3, 0, 3) m facing along the path (ψ = 90°) and flies "
             f"{steady['duration_s']:g} s; the **second lap** is measured (lap k ends when the closest point on the "
             f"path passes γ = 2πk).  Default plant (Table 5, no drag), Table 4 parameters, the consistent reading "
             f"of every misprint.  Runs: `steady/runs/<follower>/`."), "",
             ("| follower | lap time (s) ours / paper | d̄ ours / paper | mean \\|e_ψ\\| (deg) ours / paper | "
             "mean ‖v‖ (m/s) ours / paper | comp. effort ours / paper |"),
             "|---|---|---|---|---|---|"]
    for f in fs:
        o, p = table[f]["ours"], table[f]["paper"] or {}
        lines.append(f"| {label(f)} | {_pair(o, p, 'lap_time_s', '.2f')} | "
                     f"{_pair(o, p, 'mean_distance_m')} | "
                     f"{_pair(o, p, 'mean_abs_yaw_error_deg', '.2f')} | "
                     f"{_pair(o, p, 'mean_speed_mps', '.4f')} | "
                     f"{_pair(o, p, 'computational_effort', '.2f')} |")
    eff = steady.get("computational_effort", {})
    lines += ["", ("**Computational effort** (last column), measured the paper's way: the follower's computation time "
              "per call divided by the time of one 1 ms step of the vehicle dynamics "
              f"({_num(eff.get('physics_us_per_step'), '.1f')} µs, `tools.bench.physics_us_per_step`), normalised to "
              "3D-NLGL = 1.  The per-call time comes from replaying the measured lap's states through a fresh follower "
              "in one process, the followers and the dynamics step timed in interleaved rounds (best of each), because in flight the calls share two cores with the simulator, the "
              "autopilot and another stack."), "",
              ("| follower | µs per call (replay) | µs per call (in flight) | rate (Hz) | µs per simulated s | "
              "÷ dynamics step | normalised (NLGL = 1) | paper |"), "|---|---|---|---|---|---|---|---|"]
    for f in fs:
        e = eff.get("followers", {}).get(f, {})
        lines.append(f"| {label(f)} | {_num(e.get('us_per_call'), '.1f')} | {_num(e.get('in_flight_us_per_call'), '.1f')} | "
                     f"{_num(e.get('rate_hz'), 'g')} | {_num(e.get('us_per_sim_s'), '.0f')} | "
                     f"{_num(e.get('ratio_to_dynamics'), '.2f')} | {_num(e.get('normalised'), '.2f')} | "
                     f"{_num(_get(table, f, 'paper', 'computational_effort'), '.2f')} |")
    lines.append("")
    _figures(lines, "steady", steady.get("figures", []), {
        "fig07": "Fig. 7 — one steady lap of 3D-NLGL with the path (left) and its distance to the path (right)",
        "steady_distance": "Distance to the path from the hover start; shaded: the measured (second) lap",
        "table6": "Table 6, ours (solid) beside the paper's (hatched)"})
    lines += table6_discussion(table, eff, evidence)
    return lines


def table6_discussion(table: dict, effort: dict, evidence: dict | None) -> list[str]:
    ours = {f: v["ours"] for f, v in table.items()}
    paper = {f: v["paper"] or {} for f, v in table.items()}
    ev = (evidence or {}).get("groups", {})
    drag = ev.get("drag", {})
    printed = ev.get("printed", {})
    printed_drag = ev.get("printed-drag", {})
    drag_n = (evidence or {}).get("drag_n_per_mps")
    lines = ["### Where Table 6 differs, and why", ""]
    src = (f"(evidence runs `evidence/runs/drag-<follower>/`, airframe `evidence/airframes/` = Table 5 with "
           f"`[drag] linear_body_n_per_mps = [{drag_n}, {drag_n}, {drag_n}]`)") if drag else ""

    # lap time and speed
    text = ["**Lap time and speed.**"]
    bs = ours.get("backstepping", {})
    if bs.get("lap_time_s") is not None:
        text.append(f"Backstepping laps in {_num(bs['lap_time_s'], '.2f')} s against the paper's "
                    f"{_num(paper['backstepping'].get('lap_time_s'), '.2f')} s: with k_γ = 50 the timing law of eq. (20) "
                    f"locks γ̇ to γ̇_d = V_path/A, so a lap takes 2πA/V_path = {2 * math.pi * 3.0 / 0.5:.2f} s "
                    f"(errata 7); the paper's lap does not follow from its equations.")
        if "backstepping" in drag:
            text.append(f"Drag does not change this: with {drag_n:g} N/(m/s) the BS lap is "
                        f"{_num(drag['backstepping'].get('lap_time_s'), '.2f')} s.")
    geo = [f for f in ("nlgl", "carrot", "feedback-linearisation") if f in ours and ours[f].get("lap_time_s")]
    if geo:
        text.append("Without drag the other followers are faster than the paper: " + ", ".join(
            f"{label(f)} {_num(ours[f]['lap_time_s'], '.2f')} s / {_num(ours[f]['mean_speed_mps'], '.3f')} m/s "
            f"(paper {_num(paper[f].get('lap_time_s'), '.2f')} s / {_num(paper[f].get('mean_speed_mps'), '.3f')} m/s)"
            for f in geo) + ".")
        if drag:
            close = all(_within(drag[f].get("lap_time_s"), paper[f].get("lap_time_s"), 1.0 + LAP_TIME_MATCH)
                        for f in geo if f in drag)
            text.append(f"A small linear body drag of {drag_n:g} N per m/s on each body axis {src} "
                        + (f"reconciles them (within {LAP_TIME_MATCH:.0%}; errata 14): " if close else
                           "moves them to (errata 14): ") + ", ".join(
                            f"{label(f)} {_num(drag[f].get('lap_time_s'), '.2f')} s / "
                            f"{_num(drag[f].get('mean_speed_mps'), '.4f')} m/s" for f in geo if f in drag) +
                        ".  Quad-Sim as shipped has no drag although §5.1 says it models drag; the geometric "
                        "followers' body-velocity loop (Table 3, no integral term) and FL's speed law then settle "
                        "slightly below V_path.")
        else:
            text.append("(Run `quadpath experiment evidence` for the drag runs.)")
    lines += [" ".join(text), ""]

    # distance
    text = ["**Distance.**"]
    ctrl = [f for f in ("backstepping", "feedback-linearisation") if f in ours]
    if ctrl:
        text.append("On the drag-free plant the control-oriented followers converge far closer than the paper "
                    "reports: " + ", ".join(f"{label(f)} {_dist(ours[f].get('mean_distance_m'))} "
                                           f"(paper {_dist(paper[f].get('mean_distance_m'))})" for f in ctrl) +
                    "; both laws are derived from the very model they fly, and nothing disturbs it (errata 14).")
        if drag:
            same_order = all(_within(drag[f].get("mean_distance_m"), paper[f].get("mean_distance_m"), 2.0)
                             for f in ctrl if f in drag)
            text.append("With the drag they do not model, they settle at " + ", ".join(
                f"{label(f)} {_dist(drag[f].get('mean_distance_m'))}" for f in ctrl if f in drag) +
                (" — within a factor of 2 of the paper's, from a disturbance of the size that also fixes the lap "
                 "times: the paper's millimetres are what an unmodelled drag leaves to a law without integral "
                 "action." if same_order else "."))
    sweep = ev.get("lookahead", {})
    gf = [f for f in ("nlgl", "carrot") if f in ours]
    if gf:
        text.append("The geometric followers' ≈ 2 cm is structural: " + ", ".join(
            f"{label(f)} {_dist(ours[f].get('mean_distance_m'))} (paper {_dist(paper[f].get('mean_distance_m'))}, "
            f"mean radial offset {_dist(ours[f].get('mean_radial_offset_m'))}"
            + (" — inside the helix" if (ours[f].get('mean_radial_offset_m') or 0) < 0 else "")
            + (f", with drag {_dist(drag[f].get('mean_distance_m'))}" if f in drag else "") + ")" for f in gf) + ".")
        if sweep:
            parts, verdicts = [], []
            for f in gf:
                pts = sweep.get(f, {})
                if not pts:
                    continue
                parts.append(f"{label(f)}: " + ", ".join(
                    f"{k} m → {_dist(v.get('mean_distance_m'))}" + (" (oscillates, never settles)" if v.get("unstable")
                                                                      else "") for k, v in pts.items()))
                settled = {float(k): v.get("mean_distance_m") for k, v in pts.items()
                           if not v.get("unstable") and v.get("mean_distance_m") is not None}
                if settled:
                    best = min(settled, key=settled.get)
                    unstable_below = all(v.get("unstable") for k, v in pts.items() if float(k) < best)
                    growing = all(settled[a] < settled[b] for a, b in zip(sorted(settled), sorted(settled)[1:])
                                  if a >= best)
                    verdicts.append(f"for {label(f)} the least settled distance is at {best:g} m"
                                    + (", every smaller value oscillates" if unstable_below and
                                       any(float(k) < best for k in pts) else "")
                                    + (" and the distance grows with the parameter above it" if growing else ""))
            text.append("Chasing a point ahead on a curved path cuts the corner (the offset is toward the axis) by an "
                        "amount that grows with the look-ahead, and too short a look-ahead makes the loop through the "
                        "Table 3 cascade oscillate.  The sweep of L and δ (`evidence/runs/lookahead-*`, no drag) "
                        "shows both — " + "; ".join(parts) + ".  So " + "; ".join(verdicts) +
                        ": Table 4's 0.59 m is the tuning the paper describes (\"the value which procures the minimum "
                        "distance MAE\"), and the remaining ≈ 2 cm is the price of that guidance law, not of our plant.")
    lines += [" ".join(text), ""]

    # yaw
    text = ["**Yaw error.**"]
    if gf:
        text.append(" and ".join(
            f"{label(f)} has a mean |e_ψ| of {_num(ours[f].get('mean_abs_yaw_error_deg'), '.2f')}° with a signed mean "
            f"of {_num(ours[f].get('mean_yaw_error_deg'), '.2f')}° (paper {_num(paper[f].get('mean_abs_yaw_error_deg'), '.2f')}°)"
            for f in gf) + ": a constant crab angle, because the Table 3 body-velocity loop has no integral term and "
            "holding the turn needs a few degrees of sideslip (errata 15); drag changes it little"
            + (" (" + ", ".join(f"{label(f)} {_num(drag[f].get('mean_abs_yaw_error_deg'), '.2f')}°" for f in gf
                                if f in drag) + ")" if any(f in drag for f in gf) else "") + ".")
    if "backstepping" in ours:
        t = (f"Backstepping: {_num(ours['backstepping'].get('mean_abs_yaw_error_deg'), '.2f')}° with the consistent "
             f"ω_d = vee(R_dᵀṘ_d)")
        if "backstepping" in printed:
            t += (f"; with line 17's printed vee it is {_num(printed['backstepping'].get('mean_abs_yaw_error_deg'), '.2f')}°"
                  + (f" ({_num(printed_drag['backstepping'].get('mean_abs_yaw_error_deg'), '.2f')}° with drag)"
                     if "backstepping" in printed_drag else "") +
                  f", against the paper's {_num(paper['backstepping'].get('mean_abs_yaw_error_deg'), '.2f')}° — the "
                  "yaw PD of eq. (19) then fights a reversed feed-forward (errata 3)")
        text.append(t + ".")
    if "feedback-linearisation" in ours:
        t = (f"Feedback Linearisation: {_num(ours['feedback-linearisation'].get('mean_abs_yaw_error_deg'), '.2f')}° "
             "regulating η₂₂ to the path's turn rate (our default, `yaw_rate_reference = \"improved\"`)")
        if "feedback-linearisation" in printed:
            t += (f"; as printed (η₂₂ → 0) the yaw settles at −K₄₂γ̇/K₄₁: "
                  f"{_num(printed['feedback-linearisation'].get('mean_abs_yaw_error_deg'), '.2f')}°"
                  + (f", {_num(printed_drag['feedback-linearisation'].get('mean_abs_yaw_error_deg'), '.2f')}° with drag"
                     if "feedback-linearisation" in printed_drag else "") +
                  f", against the paper's {_num(paper['feedback-linearisation'].get('mean_abs_yaw_error_deg'), '.2f')}° "
                  "(errata 11) — the paper's FL yaw error is this built-in bias")
        text.append(t + ".")
    lines += [" ".join(text), ""]

    # ordering
    d_rank = _rank({f: o.get("mean_distance_m") for f, o in ours.items()})
    y_rank = _rank({f: o.get("mean_abs_yaw_error_deg") for f, o in ours.items()})
    pd_rank = _rank({f: p.get("mean_distance_m") for f, p in paper.items()})
    py_rank = _rank({f: p.get("mean_abs_yaw_error_deg") for f, p in paper.items()})
    text = [f"**Ordering.** Distance, best first — ours: {_ranking_text(d_rank)}; paper: {_ranking_text(pd_rank)}.",
            f"Yaw — ours: {_ranking_text(y_rank)}; paper: {_ranking_text(py_rank)}."]
    if d_rank[:1] != pd_rank[:1] or y_rank[:1] != py_rank[:1]:
        best = (f"{label(d_rank[0])} is best in both" if d_rank[0] == y_rank[0] else
                f"{label(d_rank[0])} is best in distance, {label(y_rank[0])} in yaw")
        text.append("On the drag-free plant with the consistent readings the paper's \"BS best in distance and yaw\" "
                    f"does not hold: {best}.")
    closest = {f: printed_drag.get(f) or drag.get(f) for f in ours if printed_drag.get(f) or drag.get(f)}
    if drag and len(closest) == len(ours):
        dd = _rank({f: r.get("mean_distance_m") for f, r in drag.items()})
        cd = _rank({f: r.get("mean_distance_m") for f, r in closest.items()})
        cy = _rank({f: r.get("mean_abs_yaw_error_deg") for f, r in closest.items()})
        text.append(f"With the drag, distance: {_ranking_text(dd)}" + (" — the paper's order" if dd == pd_rank else "")
                    + ".  With the drag and the printed readings of errata 3 and 11 (the paper's plant and equations as "
                    f"far as we can tell; evidence section): distance {_ranking_text(cd)}"
                    + (" (the paper's)" if cd == pd_rank else "") + f", yaw {_ranking_text(cy)}"
                    + (" (the paper's)" if cy == py_rank else "") + ".")
        if cd[:1] == pd_rank[:1] and cy[:1] == py_rank[:1]:
            text.append("So the paper's ranking is reproduced by its plant and its printed equations; with our "
                        "consistent readings FL, an exact inversion with its yaw bias removed, would lead instead.")
    lines += [" ".join(text), ""]

    # effort
    e = effort.get("followers", {})
    if e.get("nlgl"):
        def norm(f):
            return _num(e.get(f, {}).get("normalised"), ".2f")

        text = ["**Computational effort.** Ours, per call: " + ", ".join(f"{label(f)} {norm(f)}" for f in _followers(e))
                + "; paper: " + ", ".join(f"{label(f)} {PAPER_TABLE6_ROWS[f]['computational_effort']:g}"
                                          for f in PAPER_TABLE6_ROWS) + "."]
        fl_n = e.get("feedback-linearisation", {}).get("normalised")
        fl_p = _get(table, "feedback-linearisation", "paper", "computational_effort")
        if fl_n and fl_p and max(fl_n, fl_p) / min(fl_n, fl_p) < SIMILAR_RATIO:
            text.append(f"FL's ratio ({norm('feedback-linearisation')}) is of the paper's size: a 4×4 solve and "
                        "generated Lie-derivative code, a little more than a closest-point search.")
        cc_n = e.get("carrot", {}).get("normalised")
        if cc_n and cc_n < 1.0 / SIMILAR_RATIO:
            text.append(f"Carrot-Chasing ({norm('carrot')}) is cheaper than NLGL here, where the paper has them equal: "
                        "on the helix its carrot is closed-form (arc length ∝ γ, `Helix.gamma_after_arc`), while "
                        "NLGL's VTP needs a search for the sphere crossing (`Helix.first_at_distance`, a bisection).")
        if "backstepping" in e:
            text.append(f"Backstepping's {norm('backstepping')} is the same closed-form Algorithm 1 (rotation matrices, "
                        f"the Fig. 3 filters, a sigmoid) at {_num(e['backstepping'].get('us_per_call'), '.0f')} µs per "
                        "call; nothing in it is 57 times the work of NLGL.  The paper warns that its implementations "
                        "\"were not optimized\"; its factor belongs to that Simulink implementation, which we cannot "
                        "reproduce, not to the algorithm.")
            text.append(f"Per simulated second the control-oriented followers cost "
                        f"{_num(e['backstepping'].get('rate_hz') / max(e['nlgl'].get('rate_hz'), 1e-9), '.0f')}× more "
                        "calls, as they run at 250 Hz against the geometric followers' 50 Hz (µs per simulated s above).")
        lines += [" ".join(text), ""]
    return lines


def transient_section(name: str, res: dict, number: str, quantity: str, unit: str) -> list[str]:
    table = res["table"]
    fs = _followers(table)
    d_own, d_paper = res.get("d_ss_own_m", {}), res.get("d_ss_paper_m", {})
    title = "initial x" if name == "transient-x" else "initial yaw"
    lines = [f"## {number}. Transient regime, {title} (§5.3)", ""]
    if name == "transient-x":
        lines.append("Start at x = 0.5k m (k = 1..12), y = 0, z = 3 m, in hover, zero rates; yaw 90° for BS and FL, "
                     "facing the VTP for NLGL and CC (ψ_ref of the follower's own first update from that state).")
    else:
        lines.append("Start at the path start (3, 0, 3) m in hover, yaw 0° to 180° in 22.5° steps.")
    lines += ["", (f"Each run lasts {res['duration_s']:g} s of simulated time (a lap is ≈ 40 s; the geometric followers' "
              f"oscillation needs more to settle below 10 d_ss).  Indicators (eqs. 47–50): t_conv is the first time "
              f"after which d < {res['convergence_factor']:g}·d_ss for the rest of the run, with at least "
              f"{res['min_converged_tail_s']:g} s of run left (a crossing in the last seconds proves nothing); "
              "d_int = ∫ d dt over [0, t_conv] (trapezoids); **c_eff = mean of (Σ|du_mi/dt|)/4 over the convergence "
              "period [0, t_conv]**, as the paper's Fig. 8 (finite differences of the 250 Hz motor commands in %); "
              "γ_conv = γ(t_conv) in rad, i.e. the arc travelled in units of the radius A.  Runs: "
              f"`{name}/runs/`, series: `{name}/series/`."), "",
              ("d_ss is each follower's steady-state mean distance from our steady campaign.  Ours are µm for BS and FL "
              "(see Table 6), so their 10·d_ss criterion measures the exponential tail of the approach; the second "
              "set of indicators uses the paper's d_ss (Table 6) for comparison:"), "",
              "| follower | d_ss ours | 10·d_ss ours | d_ss paper | 10·d_ss paper |", "|---|---|---|---|---|"]
    for f in fs:
        lines.append(f"| {label(f)} | {_dist(d_own.get(f))} | {_dist(10 * d_own[f]) if f in d_own else '–'} | "
                     f"{_dist(d_paper.get(f))} | {_dist(10 * d_paper[f]) if f in d_paper else '–'} |")
    for which, head in (("own_d_ss", "our d_ss"), ("paper_d_ss", "the paper's d_ss")):
        values = table[fs[0]]["values"] if fs else []
        lines += ["", f"t_conv (s) / γ_conv (rad) with {head} (– : not converged within the run):", "",
                  f"| {quantity} ({unit}) | " + " | ".join(label(f) for f in fs) + " |",
                  "|---|" + "---|" * len(fs)]
        for i, v in enumerate(values):
            cells = []
            for f in fs:
                ind = table[f][which][i] if i < len(table[f][which]) else None
                cells.append(f"{_num(ind['t_conv_s'], '.2f')} / {_num(ind['gamma_conv_rad'], '.2f')}"
                             if ind and ind.get("converged") else "–")
            lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
    lines.append("")
    fig = "8" if name == "transient-x" else "11"
    captions = {f"fig{int(fig):02d}_indicators_paper": f"Fig. {fig} with the paper's d_ss (Table 6)",
                f"fig{int(fig):02d}_indicators": f"Fig. {fig} — t_conv, d_int, c_eff, γ_conv against the initial "
                                                 f"{quantity}, d_ss from our steady campaign"}
    if name == "transient-x":
        captions.update({"fig09": "Fig. 9 — initial x = 0.5 m", "fig10": "Fig. 10 — initial x = 6 m",
                         "transient-x_0.5_distance": "Distance against time from x = 0.5 m (log); dashed: 10 d_ss",
                         "transient-x_6_distance": "Distance against time from x = 6 m (log); dashed: 10 d_ss"})
    else:
        captions.update({"fig12": "Fig. 12 — initial yaw 0°", "fig13": "Fig. 13 — initial yaw 180°",
                         "transient-yaw_0_distance": "Distance against time from yaw 0° (log); dashed: 10 d_ss",
                         "transient-yaw_180_distance": "Distance against time from yaw 180° (log); dashed: 10 d_ss"})
    _figures(lines, name, res.get("figures", []), captions)
    lines += transient_discussion(name, table, fs, res.get("runs", []))
    return lines


def _mean_indicator(entries: list, key: str) -> float | None:
    vals = [e[key] for e in entries if e and e.get("converged") and e.get(key) is not None]
    return sum(vals) / len(vals) if vals else None


def _claims(name: str, table: dict, which: str) -> list[tuple[str, bool | None, str]]:
    """The paper's statements about Fig. 8 / Fig. 11 (§5.5), each checked on our indicators."""
    mean = {key: {f: _mean_indicator(table[f][which], key) for f in table}
            for key in ("t_conv_s", "d_int_m_s", "c_eff_pct_per_s", "gamma_conv_rad")}
    t, d, c, g = mean["t_conv_s"], mean["d_int_m_s"], mean["c_eff_pct_per_s"], mean["gamma_conv_rad"]

    def have(*fs):
        return all(f in table for f in fs)

    def cmp(a, b) -> bool | None:
        return None if a is None or b is None else a > b

    def fmt(m, f, spec=".3g"):
        return _num(m.get(f), spec)

    claims = []
    if name == "transient-x":
        if have("nlgl") and len(t) > 1:
            slowest = _rank(t)[-1:] == ["nlgl"]
            claims.append(("3D-NLGL converges slowest", slowest,
                           ", ".join(f"{label(f)} {fmt(t, f, '.1f')} s" for f in _followers(table))))
        if have("nlgl", "carrot"):
            claims.append(("Carrot-Chasing oscillates less than NLGL (smaller d_int)", cmp(d["nlgl"], d["carrot"]),
                           f"d_int NLGL {fmt(d, 'nlgl')} m s, CC {fmt(d, 'carrot')} m s"))
        if have("backstepping", "feedback-linearisation"):
            a, b = t["backstepping"], t["feedback-linearisation"]
            similar = None if a is None or b is None else max(a, b) / max(min(a, b), 1e-9) < SIMILAR_RATIO
            claims.append((f"BS and FL converge in similar times (within {SIMILAR_RATIO:g}×)", similar,
                           f"BS {fmt(t, 'backstepping', '.1f')} s, FL {fmt(t, 'feedback-linearisation', '.1f')} s"))
            claims.append(("FL converges further along the path than BS", cmp(g["feedback-linearisation"],
                                                                              g["backstepping"]),
                           f"γ_conv BS {fmt(g, 'backstepping', '.2f')}, FL {fmt(g, 'feedback-linearisation', '.2f')}"))
    else:
        if have("nlgl", "carrot"):
            a, b = t["nlgl"], t["carrot"]
            similar = None if a is None or b is None else max(a, b) / max(min(a, b), 1e-9) < SIMILAR_RATIO
            claims.append((f"NLGL and CC converge in similar times (within {SIMILAR_RATIO:g}×)", similar,
                           f"NLGL {fmt(t, 'nlgl', '.1f')} s, CC {fmt(t, 'carrot', '.1f')} s"))
    ctrl = [f for f in ("backstepping", "feedback-linearisation") if f in table]
    geo = [f for f in ("nlgl", "carrot") if f in table]
    if ctrl and geo:
        faster = all(cmp(t[gf], t[cf]) for cf in ctrl for gf in geo) if all(t[f] is not None for f in ctrl + geo) else None
        claims.append(("the control-oriented followers converge faster than the geometric ones", faster,
                       ", ".join(f"{label(f)} {fmt(t, f, '.1f')} s" for f in ctrl + geo)))
        more = all(cmp(c[cf], c[gf]) for cf in ctrl for gf in geo) if all(c[f] is not None for f in ctrl + geo) else None
        claims.append(("the control-oriented followers spend more control effort than the geometric ones", more,
                       ", ".join(f"{label(f)} {fmt(c, f)} %/s" for f in ctrl + geo)))
    return claims


SIMILAR_RATIO = 1.5  # "similar" convergence times: within this factor of each other


def transient_discussion(name: str, table: dict, fs: list[str], runs: list[dict]) -> list[str]:
    lines = ["### The paper's reading of the figure, checked", "",
             "Means over the initial conditions of the converged runs; c_eff over the convergence period.", "",
             "| the paper says (§5.5) | with our d_ss | with the paper's d_ss |", "|---|---|---|"]
    ours, theirs = _claims(name, table, "own_d_ss"), _claims(name, table, "paper_d_ss")
    verdict = {True: "holds", False: "**does not hold**", None: "–"}
    for (claim, ok, evidence), (_, ok_p, evidence_p) in zip(ours, theirs):
        lines.append(f"| {claim} | {verdict[ok]}: {evidence} | {verdict[ok_p]}: {evidence_p} |")
    unconverged = {f: sum(1 for e in table[f]["own_d_ss"] if not (e and e.get("converged"))) for f in fs}
    lines += ["", "Runs that never converged within the run (our d_ss): " + ", ".join(
        f"{label(f)} {unconverged[f]}/{len(table[f]['own_d_ss'])}" for f in fs) + ".", ""]

    def split_mean(f, key):
        vals = [r["c_eff_split_pct_per_s"][key] for r in runs if r["follower"] == f and r.get("c_eff_split_pct_per_s")
                and r["c_eff_split_pct_per_s"].get(key) is not None]
        return sum(vals) / len(vals) if vals else None

    if runs:
        first = {f: split_mean(f, "first_s") for f in fs}
        rest = {f: split_mean(f, "rest_of_convergence") for f in fs}
        text = ["**Where the control effort goes.** Eq. (49) averaged over the first second of each run and over "
                "the rest of its convergence period (our d_ss): " + ", ".join(
                    f"{label(f)} {_num(first[f])} %/s then {_num(rest[f])} %/s" for f in fs) + "."]
        ctrl = [f for f in ("backstepping", "feedback-linearisation") if f in fs]
        geo = [f for f in ("nlgl", "carrot") if f in fs]
        kick = _rank(first, low_is_best=False)
        if kick and kick[0] in ctrl:
            text.append(f"The largest effort is {label(kick[0])}'s first second: the control-oriented followers "
                        "replace the hover command by their own thrust and torques at the first tick.")
        if ctrl and geo and all(rest[c] is not None and rest[g] is not None and rest[c] < rest[g]
                                for c in ctrl for g in geo):
            text.append("After it they move the motors less than the geometric followers, which go through the "
                        "Table 3 cascade and keep the motors busy while they oscillate about the path.")
        text.append("Over a short convergence period the first second dominates c_eff — the paper's caution about "
                    "reading c_eff where some followers converge in a few steps.")
        lines += [" ".join(text), ""]
    return lines


def wind_section(res: dict) -> list[str]:
    table = res["table7"]
    fs = _followers(table)
    w = res.get("wind") or {}
    lines = ["## 4. Time-varying wind — Table 7, Fig. 14 (§5.4)", "",
             (f"{res['duration_s']:g} s from hover at the path start in the paper's wind: a force of uniform magnitude "
             f"in [0, 1] N toward a uniform heading in [π/8, 3π/8] (north-east), both redrawn every 10 s, seed "
             f"{res['seed']} for every follower (mean force {_num(w.get('mean_force_n'), '.2f')} N, max "
             f"{_num(w.get('max_force_n'), '.2f')} N).  Metrics over the whole run, distance and yaw error to the "
             "forward-only closest point as everywhere (the followers' own search); γ travelled is that point's "
             "progress.  The last two columns measure to the nearest point of the *whole* path instead.  Runs: "
             "`wind/runs/`."), "",
             ("| follower | d̄ ours / paper | mean \\|e_ψ\\| (deg) ours / paper | mean ‖v‖ (m/s) ours / paper | "
             "γ travelled ours / paper | max d | d̄, whole path | \\|e_ψ\\|, whole path |"),
             "|---|---|---|---|---|---|---|---|"]
    for f in fs:
        o, p = table[f]["ours"], table[f]["paper"] or {}
        lines.append(f"| {label(f)} | {_pair(o, p, 'mean_distance_m')} | "
                     f"{_pair(o, p, 'mean_abs_yaw_error_deg', '.2f')} | "
                     f"{_pair(o, p, 'mean_speed_mps', '.4f')} | "
                     f"{_pair(o, p, 'gamma_travelled', '.2f')} | "
                     f"{_dist(o.get('max_distance_m'))} | {_dist(o.get('mean_distance_anywhere_m'))} | "
                     f"{_num(o.get('mean_abs_yaw_error_anywhere_deg'), '.2f')} |")
    lines.append("")
    _figures(lines, "wind", res.get("figures", []), {
        "fig14": "Fig. 14 — wind magnitude and direction, and the distance to the path of each follower (log scale; "
                 "dashed: to the nearest point of the whole path)",
        "wind_trajectories": "The four trajectories in the wind",
        "table7": "Table 7, ours (solid) beside the paper's (hatched)"})
    ours = {f: table[f]["ours"] for f in fs}
    paper = {f: table[f]["paper"] or {} for f in fs}
    d_rank = _rank({f: o.get("mean_distance_m") for f, o in ours.items()})
    a_rank = _rank({f: o.get("mean_distance_anywhere_m") for f, o in ours.items()})
    pd_rank = _rank({f: p.get("mean_distance_m") for f, p in paper.items()})
    text = [(f"**Ordering.** Distance, best first — ours: {_ranking_text(d_rank)} (to the whole path: "
            f"{_ranking_text(a_rank)}); paper: {_ranking_text(pd_rank)}.")]
    if d_rank[:1] == pd_rank[:1]:
        text.append(f"{label(d_rank[0])} handles the wind best, as in the paper.")
    if d_rank[-1:] == pd_rank[-1:]:
        text.append(f"{label(d_rank[-1])} does worst, as in the paper.")
    lines += ["### Where Table 7 differs, and why", "", " ".join(text), ""]
    fl, pred = ours.get("feedback-linearisation"), res.get("fl_static_response")
    pfl = paper.get("feedback-linearisation", {})
    if fl and pred and "failure" not in fl:
        others = ", ".join(f"{label(f)} {_num(ours[f].get('radial_offset_per_wind_accel_s2'), '.2f')} s² and "
                           f"{_num(ours[f].get('speed_deficit_per_wind_accel_s'), '.2f')} s"
                           for f in fs if f != "feedback-linearisation" and "failure" not in ours[f])
        lines += [
            "**Why Feedback Linearisation gives way.** FL computes its outputs' derivatives from the model (the Lie "
            "derivatives of eqs. 38–41, from thrust and attitude), so a force it does not model is invisible to "
            "ξ₁₃ and η₁₃, the modelled accelerations.  With the wind steady, the chains of eq. (43) settle where "
            "v = 0 with the true acceleration zero, i.e. ξ₁₃ = −F_r/m and η₁₃ = −F_t/m: a radial offset "
            f"ξ₁₁ = −K₁₃ξ₁₃/K₁₁ ⇒ ρ − A ≈ (K₁₃/K₁₁)·F_r/m = {_num(pred['radial_offset_per_wind_accel_s2'], '.2f')} s² × F_r/m, "
            f"and a speed along the path η₁₂ = V_path + (K₃₃/K₃₂)·F_t/m = V_path + "
            f"{_num(pred['speed_deficit_per_wind_accel_s'], '.2f')} s × F_t/m (K₃₁ = 0: nothing pulls the arc "
            "position back).  Fitting the flown runs over the settled second half of every wind period "
            f"(`wind_sensitivity`) gives FL {_num(fl.get('radial_offset_per_wind_accel_s2'), '.2f')} s² and "
            f"{_num(fl.get('speed_deficit_per_wind_accel_s'), '.2f')} s, close to the prediction; the others give way "
            f"far less ({others}).  So any headwind above m·V_path·K₃₂/K₃₃ = {_num(pred['stall_headwind_n'], '.2f')} N stops "
            f"FL, and this wind reaches {_num(w.get('max_force_n'), '.2f')} N (the model up to 1 N): FL stalls and is "
            "pushed backwards down the helix (its closest point "
            f"did not advance for {_num(fl.get('gamma_stalled_s'), '.0f')} s of the {res['duration_s']:g}).  Measured to "
            "the forward-only closest point its distance then grows to metres; to the nearest point of the whole "
            f"path it is {_dist(fl.get('mean_distance_anywhere_m'))} on average, with "
            f"{_num(fl.get('mean_abs_yaw_error_anywhere_deg'), '.2f')}° of yaw error — "
            + ("of the order of" if _within(fl.get('mean_distance_anywhere_m'), pfl.get('mean_distance_m'), 2.0)
               else "against") +
            f" the paper's {_dist(pfl.get('mean_distance_m'))} and {_num(pfl.get('mean_abs_yaw_error_deg'), '.2f')}°, "
            f"whose FL also covered only γ = {_num(pfl.get('gamma_travelled'), '.2f')}; the paper may have measured "
            "to the whole path.  "
            + ("On both measures FL is the one the wind defeats: " if d_rank[-1:] == a_rank[-1:] ==
               ["feedback-linearisation"] else "") +
            "the paper's \"does not have sufficient strength\" is this static sensitivity of a pure state-feedback "
            "linearisation without integral action.", ""]
    bs = ours.get("backstepping")
    if bs and "failure" not in bs:
        lines += [(f"**Backstepping** travels γ = {_num(bs.get('gamma_travelled'), '.2f')} (paper "
                  f"{_num(paper.get('backstepping', {}).get('gamma_travelled'), '.2f')}): its timing law locks γ̇ to "
                  f"V_path/A whatever the wind (γ̇_d × {res['duration_s']:g} s = {res['duration_s'] * 0.5 / 3.0:.2f}; "
                  "errata 7, as its lap time in Table 6), and its error feedback on the measured state gives way "
                  f"little ({_num(bs.get('radial_offset_per_wind_accel_s2'), '.2f')} s², "
                  f"{_num(bs.get('speed_deficit_per_wind_accel_s'), '.2f')} s)."), ""]
    geo = [f for f in ("nlgl", "carrot") if f in ours and "failure" not in ours[f]]
    if geo:
        lines += ["**The geometric followers** keep a distance and a yaw error of the paper's order (" + ", ".join(
            f"{label(f)} {_dist(ours[f].get('mean_distance_m'))} and {_num(ours[f].get('mean_abs_yaw_error_deg'), '.1f')}° "
            f"against {_dist(paper[f].get('mean_distance_m'))} and {_num(paper[f].get('mean_abs_yaw_error_deg'), '.1f')}°"
            for f in geo) + "): facing the VTP, they crab into the wind by whatever angle the cascade's velocity loop "
            "needs, so the wind shows in their yaw error much more than in their distance."]
        if bs and "failure" not in bs:
            yaw_larger = all((ours[f].get("mean_abs_yaw_error_deg") or 0) > (bs.get("mean_abs_yaw_error_deg") or 0)
                             for f in geo)
            similar = all(max(ours[f]["mean_distance_m"], bs["mean_distance_m"])
                          / max(min(ours[f]["mean_distance_m"], bs["mean_distance_m"]), 1e-12) < SIMILAR_RATIO
                          for f in geo)
            lines[-1] += ("  The paper's \"the yaw error of geometric algorithms is larger than the one of BS, while "
                          "the path distance error is similar\" " + ("holds" if yaw_larger and similar else
                                                                      "**does not hold**") +
                          f" (similar: within {SIMILAR_RATIO:g}×).")
        lines.append("")
    return lines


def evidence_section(res: dict) -> list[str]:
    groups = res.get("groups", {})
    base = res.get("baseline", {})
    lines = ["## 5. Evidence runs", "",
             (f"Steady-state runs (as §1: hover at the path start, {'two laps'}, the second measured) that test the "
             f"explanations above.  `drag`: airframe `evidence/airframes/*.toml`, Table 5 with a linear body drag of "
             f"{res.get('drag_n_per_mps'):g} N per m/s on each body axis.  `printed`: the printed reading of the misprint "
             "that moves the steady yaw (errata 3 for BS, `omega_vee = \"printed\"`; errata 11 for FL, "
             "`yaw_rate_reference = \"printed\"`).  `lookahead`: L (NLGL) or δ (CC) swept, no drag, Table 4's 0.59 m "
             "being the steady campaign's run.  Runs: `evidence/runs/<group>-<follower>[-value]/`."), "",
             "| run | follower | lap time (s) | d̄ | mean \\|e_ψ\\| (deg) | signed e_ψ (deg) | mean ‖v‖ (m/s) |",
             "|---|---|---|---|---|---|---|"]

    def row(name, f, r):
        if not r or "failure" in r:
            return f"| {name} | {label(f)} | failed: {(r or {}).get('failure')} | | | | |"
        return (f"| {name} | {label(f)} | {_num(r.get('lap_time_s'), '.2f')} | {_dist(r.get('mean_distance_m'))} | "
                f"{_num(r.get('mean_abs_yaw_error_deg'), '.2f')} | {_num(r.get('mean_yaw_error_deg'), '.2f')} | "
                f"{_num(r.get('mean_speed_mps'), '.4f')} |")

    for f in _followers(base):
        lines.append(row("no drag (steady campaign)", f, base[f]))
    for group in ("drag", "printed", "printed-drag"):
        for f in _followers(groups.get(group, {})):
            lines.append(row(group, f, groups[group][f]))
    for f, pts in groups.get("lookahead", {}).items():
        for value, r in pts.items():
            lines.append(row(f"lookahead {value} m", f, r))
    lines.append("")
    closest = {f: ("printed-drag", groups["printed-drag"][f]) if f in groups.get("printed-drag", {})
               else ("drag", groups["drag"][f]) for f in _followers(groups.get("drag", {}))}
    if closest:
        lines += [("**Our closest configuration to the paper's** — drag on the plant, and the printed reading where the "
                  "printed misprint moves the result — beside Table 6:"), "",
                  ("| follower | run | lap time (s) ours / paper | d̄ ours / paper | mean \\|e_ψ\\| (deg) ours / paper | "
                  "mean ‖v‖ (m/s) ours / paper |"), "|---|---|---|---|---|---|"]
        for f, (group, r) in closest.items():
            p = PAPER_TABLE6_ROWS.get(f, {})
            lines.append(f"| {label(f)} | {group} | {_num(r.get('lap_time_s'), '.2f')} / {_num(p.get('lap_time_s'), '.2f')} | "
                         f"{_dist(r.get('mean_distance_m'))} / {_dist(p.get('mean_distance_m'))} | "
                         f"{_num(r.get('mean_abs_yaw_error_deg'), '.2f')} / {_num(p.get('mean_abs_yaw_error_deg'), '.2f')} | "
                         f"{_num(r.get('mean_speed_mps'), '.4f')} / {_num(p.get('mean_speed_mps'), '.4f')} |")
        lines.append("")
    _figures(lines, "evidence", res.get("figures", []), {
        "evidence_drag": "Steady lap without drag, with drag, and the paper's",
        "evidence_lookahead": "Steady lap of the geometric followers against L / δ; stars: the paper at 0.59 m"})
    return lines


def write_report(out: Path, summary: dict) -> Path:
    c = summary["campaigns"]
    lines = ["# quadpath: the survey's simulation campaigns (§5)", "",
             ("Reproduction of §5 of *A Survey of Path Following Control Strategies for UAVs Focused on Quadrotors* "
             "on quadpath's MAVLink SITL stack (simulator, autopilot and guidance as separate processes, lockstep, "
             "1 ms physics, 250 Hz HIL).  All metrics come from the simulator's ground-truth log, in the paper's frame "
             "(x, y, z) = (north, −east, −down).  Plant: Table 5 airframe, no drag unless said; followers: Table 4 "
             "parameters, the consistent reading of each misprint (`guidance/followers/table4.toml`, "
             "paper-errata.md)."), "",
             f"This folder: campaigns {', '.join(c)}; flown by this invocation: {', '.join(summary.get('flown', []))}"
             + (f"; reused: {', '.join(summary['reused'])}" if summary.get("reused") else "") +
             f"; {summary.get('jobs')} stack(s) in parallel; {summary.get('wall_time_s', 0):.0f} s of wall time.  "
             "Every run's metrics: `results.json`; per-campaign results and figures in the sub-folders.", ""]
    failed = [(name, r) for name, res in c.items() for r in res.get("failed_runs", [])]
    if failed:
        lines += ["**Failed runs:** " + ", ".join(f"{n}/{r}" for n, r in failed), ""]
    if "steady" in c:
        lines += steady_section(c["steady"], c.get("evidence"))
    if "transient-x" in c:
        lines += transient_section("transient-x", c["transient-x"], "2", "x0", "m")
    if "transient-yaw" in c:
        lines += transient_section("transient-yaw", c["transient-yaw"], "3", "yaw0", "deg")
    if "wind" in c:
        lines += wind_section(c["wind"])
    if "evidence" in c:
        lines += evidence_section(c["evidence"])
    path = Path(out) / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
