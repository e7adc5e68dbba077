"""A campaign file's summary report (markdown): what was flown, the mean distance per follower and
condition, each parameter grid's effect, and every run that did not complete."""

from __future__ import annotations

import json
from pathlib import Path

from tools.formatting import distance, number
from tools.sweep_results import table


def write_sweep_report(path: Path, summary: dict) -> None:
    rows = summary["rows"]
    followers = summary["followers"]
    by_status: dict[str, int] = {}
    for r in rows:
        by_status[r["status"]] = by_status.get(r["status"], 0) + 1
    fph = summary.get("flights_per_hour")
    lines = [f"# Campaign {summary['campaign']}", "",
             f"From `{summary['file']}`: {summary['runs']} runs — "
             + ", ".join(f"{n} {s}" for s, n in sorted(by_status.items())) + ".",
             f"This invocation flew {summary['flown']} on {summary['workers']} worker(s) in "
             f"{summary['wall_time_s']:.0f} s" + (f" ({fph:.0f} flights per hour)" if fph else "")
             + f"; {summary['reused']} were already done (same configuration key).", "",
             "## Mean distance to the path (m)", "",
             "Mean over the runs of each cell that flew to their end (seeds, parameter values, start "
             "offsets); in brackets: those runs / the cell's runs.", ""]
    conditions, cells = table(rows, followers)
    lines.append("| follower | " + " | ".join(conditions) + " |")
    lines.append("|---|" + "---:|" * len(conditions))
    for f in followers:
        cell = []
        for c in conditions:
            e = cells[c][f]
            cell.append("refused" if not e["runs"] else f"{distance(e['mean_distance_m'], 4)} "
                        f"({e['completed']}/{e['runs']})")
        lines.append(f"| {f} | " + " | ".join(cell) + " |")
    for name in summary.get("figures", []):
        lines += ["", f"![mean distance per follower and condition]({name})"]
    swept = [f for f in followers if len({json.dumps(r.get("params"), sort_keys=True)
                                          for r in rows if r["follower"] == f}) > 1]
    if swept:
        lines += ["", "## Parameter grids", "",
                  "Mean over the runs with those parameter values that flew to their end (every path, wind and "
                  "seed).", "",
                  "| follower | parameters | mean distance m | max distance m | mean abs yaw error deg | flown |",
                  "|---|---|---:|---:|---:|---:|"]
        for f in swept:
            groups: dict[str, list[dict]] = {}
            for r in rows:
                if r["follower"] == f and r["status"] != "refused":
                    groups.setdefault(json.dumps(r.get("params"), sort_keys=True), []).append(r)
            for params, mine in groups.items():
                done = [r for r in mine if r["status"] == "ok"]
                lines.append(f"| {f} | `{params}` | {_mean(done, 'mean_distance_m', '.4f')} | "
                             f"{_mean(done, 'max_distance_m', '.4f')} | {_mean(done, 'mean_abs_yaw_error_deg', '.2f')}"
                             f" | {len(done)}/{len(mine)} |")
    short = sum(1 for r in rows if r["status"] == "ok" and not r.get("course_completed"))
    if short:
        lines += ["", f"{short} run(s) ended before the end of their course (`course_completed` false): "
                      "their metrics are over the time they flew."]
    odd = [r for r in rows if r["status"] != "ok"]
    if odd:
        lines += ["", "## Runs not flown to their end", "", "| run | status | why |", "|---|---|---|"]
        for r in odd:
            why = str(r.get("failure") or "").replace("|", "/").replace("\n", " ")[:160]
            lines.append(f"| {r['name']} | {r['status']} | {why} |")
    lines += ["", "Every row, with its configuration key and its truth log's SHA-256: `results.csv`, `results.json`.",
              ""]
    Path(path).write_text("\n".join(lines))


def _mean(rows: list[dict], key: str, spec: str) -> str:
    values = [r[key] for r in rows if r.get(key) is not None]
    return number(sum(values) / len(values), spec) if values else "–"
