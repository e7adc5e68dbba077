"""§5 of the report: the evidence runs (drag, printed misprints, L / δ sweep) and our closest
configuration to the paper's beside Table 6."""

from __future__ import annotations

from tools.experiments.steady import STEADY_LAPS
from tools.formatting import distance, number
from tools.metrics import PAPER_TABLE6
from tools.plots import label
from tools.report.common import (
    count_word,
    figures,
    followers,
    ordinal,
    short,
    table4_lookahead,
)

ERRATA = {"backstepping": 3, "feedback-linearisation": 11}  # paper-errata.md items of the printed variants
INTRO = ("Steady-state runs (as §1: hover at the path start, {laps} laps, the {lap} measured) that test the "
         "explanations above.  `drag`: airframe `evidence/airframes/*.toml`, Table 5 with a linear body drag of "
         "{drag:g} N per m/s on each body axis.  `printed`: the printed reading of the misprint that moves the steady "
         "yaw ({printed}).  `lookahead`: L (NLGL) or δ (CC) swept, no drag, Table 4's {table4} m being the steady "
         "campaign's run.  Runs: `evidence/runs/<group>-<follower>[-value]/`.")


def printed_text(variants: dict[str, dict]) -> str:
    """``errata 3 for BS, `omega_vee = "printed"`; ...``."""
    if not variants:
        return "none flown"
    return "; ".join(f"errata {ERRATA.get(f, '?')} for {short(f)}, "
                     + ", ".join(f"`{k} = \"{v}\"`" for k, v in params.items())
                     for f, params in variants.items())


def _row(name: str, f: str, r: dict | None) -> str:
    if not r or "failure" in r:
        return f"| {name} | {label(f)} | failed: {(r or {}).get('failure')} | | | | |"
    return (f"| {name} | {label(f)} | {number(r.get('lap_time_s'), '.2f')} | {distance(r.get('mean_distance_m'))} | "
            f"{number(r.get('mean_abs_yaw_error_deg'), '.2f')} | {number(r.get('mean_yaw_error_deg'), '.2f')} | "
            f"{number(r.get('mean_speed_mps'), '.4f')} |")


def evidence_section(res: dict) -> list[str]:
    groups = res.get("groups", {})
    base = res.get("baseline", {})
    lines = ["## 5. Evidence runs", "",
             INTRO.format(laps=count_word(STEADY_LAPS), lap=ordinal(STEADY_LAPS), drag=res.get("drag_n_per_mps"),
                          printed=printed_text(res.get("printed_variants", {})), table4=table4_lookahead()), "",
             "| run | follower | lap time (s) | d̄ | mean \\|e_ψ\\| (deg) | signed e_ψ (deg) | mean ‖v‖ (m/s) |",
             "|---|---|---|---|---|---|---|"]
    for f in followers(base):
        lines.append(_row("no drag (steady campaign)", f, base[f]))
    for group in ("drag", "printed", "printed-drag"):
        for f in followers(groups.get(group, {})):
            lines.append(_row(group, f, groups[group][f]))
    for f, pts in groups.get("lookahead", {}).items():
        for value, r in pts.items():
            lines.append(_row(f"lookahead {value} m", f, r))
    lines.append("")
    # the printed reading where the misprint moves the result, with the drag: the paper's plant and equations
    closest = {f: ("printed-drag", groups["printed-drag"][f]) if f in groups.get("printed-drag", {})
               else ("drag", groups["drag"][f]) for f in followers(groups.get("drag", {}))}
    if closest:
        lines += [("**Our closest configuration to the paper's** — drag on the plant, and the printed reading where "
                   "the printed misprint moves the result — beside Table 6:"), "",
                  ("| follower | run | lap time (s) ours / paper | d̄ ours / paper | "
                   "mean \\|e_ψ\\| (deg) ours / paper | mean ‖v‖ (m/s) ours / paper |"), "|---|---|---|---|---|---|"]
        for f, (group, r) in closest.items():
            p = PAPER_TABLE6.get(f, {})
            lines.append(f"| {label(f)} | {group} | {number(r.get('lap_time_s'), '.2f')} / "
                         f"{number(p.get('lap_time_s'), '.2f')} | "
                         f"{distance(r.get('mean_distance_m'))} / {distance(p.get('mean_distance_m'))} | "
                         f"{number(r.get('mean_abs_yaw_error_deg'), '.2f')} / "
                         f"{number(p.get('mean_abs_yaw_error_deg'), '.2f')} | "
                         f"{number(r.get('mean_speed_mps'), '.4f')} / {number(p.get('mean_speed_mps'), '.4f')} |")
        lines.append("")
    figures(lines, "evidence", res.get("figures", []), {
        "evidence_drag": "Steady lap without drag, with drag, and the paper's",
        "evidence_lookahead": f"Steady lap of the geometric followers against L / δ; stars: the paper at "
                              f"{table4_lookahead()} m"})
    return lines
