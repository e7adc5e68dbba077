"""The leaderboard's ``report.md``: the ranking, each path's table, and every run that did not finish
its lap with the reason — read from the campaign's results, nothing flown here."""

from __future__ import annotations

from pathlib import Path

from tools.formatting import distance, number
from tools.plots import label

COLUMNS = (("mean_distance_m", "mean d", None), ("max_distance_m", "max d", None),
           ("mean_abs_yaw_error_deg", "mean \\|e_ψ\\| (°)", ".2f"), ("lap_time_s", "lap (s)", ".1f"),
           ("control_effort", "effort (%/s)", ".2f"), ("compute_us_mean", "µs/call", ".0f"))


def _cell(row: dict, key: str, spec: str | None) -> str:
    return distance(row.get(key)) if spec is None else number(row.get(key), spec)


def _ranking(results: dict) -> list[str]:
    lines = ["| # | follower | completed | mean d | worst max d | mean \\|e_ψ\\| (°) | mean lap (s) | effort (%/s) | "
             "µs/call | not completed |", "|---|---|---|---|---|---|---|---|---|---|"]
    for e in results["ranking"]:
        missing = ", ".join(f"{e[k]} {k}" for k in ("incomplete", "failed", "refused") if e[k]) or "–"
        lines.append(f"| {e['place']} | {label(e['follower'])} | {e['completed']}/{e['runs']} | "
                     f"{distance(e['mean_distance_m'])} | {distance(e['worst_distance_m'])} | "
                     f"{number(e['mean_abs_yaw_error_deg'], '.2f')} | {number(e['lap_time_s'], '.1f')} | "
                     f"{number(e['control_effort'], '.2f')} | {number(e['compute_us_mean'], '.0f')} | {missing} |")
    return lines


def _path_table(rows: list[dict], path: str, order: list[str], conditions: list[str]) -> list[str]:
    lines = [f"### {path}", "", "| follower | condition | " + " | ".join(t for _, t, _ in COLUMNS) + " | status |",
             "|---|---|" + "---|" * (len(COLUMNS) + 1)]
    for f in order:
        for c in conditions:
            r = next((r for r in rows if r["follower"] == f and r["path"] == path and r["condition"] == c), None)
            if r is None:
                continue
            if r["status"] == "refused":
                if c == conditions[0]:
                    lines.append(f"| {label(f)} | all | " + " | ".join("–" for _ in COLUMNS) + " | refused |")
                continue
            cells = " | ".join(_cell(r, k, spec) for k, _, spec in COLUMNS)
            lines.append(f"| {label(f)} | {c} | {cells} | {r['status']} |")
    return lines + [""]


def _winners(rows: list[dict], paths: list[str]) -> list[str]:
    """Per path, the follower with the least mean distance over its completed runs there."""
    out = []
    for path in paths:
        done = {}
        for r in rows:
            if r["path"] == path and r["status"] == "ok" and r["mean_distance_m"] is not None:
                done.setdefault(r["follower"], []).append(r["mean_distance_m"])
        if done:
            best = min(done, key=lambda f: sum(done[f]) / len(done[f]))
            out.append(f"{path}: {label(best)} ({distance(sum(done[best]) / len(done[best]))})")
    return out


def write_leaderboard_report(path: Path, results: dict) -> Path:
    rows, order = results["rows"], [e["follower"] for e in results["ranking"]]
    conditions = results["conditions"]
    flown = [r for r in rows if r["status"] != "refused"]
    lines = ["# quadpath leaderboard", "",
             (f"{len(order)} followers × {len(results['paths'])} paths ({', '.join(results['paths'])}) × "
              f"{len(conditions)} conditions ({', '.join(conditions)}): {len(flown)} lockstep runs, each one lap from "
              "hover at the path start, facing along it, every follower with its one documented parameter set.  "
              "Wind: the paper's model (§5.4: 0–1 N toward north-east, redrawn every 10 s), one history per seed, the "
              "same for every follower.  Metrics from the simulator's truth log over the lap, as `quadpath fly`: "
              "distance to the path, yaw error to its tangent, eq. (49)'s control effort, the follower's compute "
              f"time per call.  {number(results.get('total_wall_time_s'), '.0f')} s of wall time."), "",
             "## Ranking", "", "Most runs completed first, then the smallest mean distance over the completed runs.",
             ""]
    lines += _ranking(results)
    winners = "; ".join(_winners(rows, results["paths"]))
    lines += ["", f"Best on each path (mean distance over its completed runs): {winners}.", ""]
    for name in results.get("figures", []):
        caption = ("Steady lap on every path, seen from above" if "tracks" in name else
                   "The ranking: mean distance and completed runs")
        lines += [f"![{caption}]({name})", "", f"*{caption}*", ""]
    lines += ["## Each path", ""]
    for p in results["paths"]:
        lines += _path_table(rows, p, order, conditions)
    unfinished = [r for r in rows if r["status"] != "ok"]
    lines += ["## Runs that did not complete their lap", ""]
    if unfinished:
        lines += ["| follower | path | condition | status | why |", "|---|---|---|---|---|"]
        seen = set()
        for r in unfinished:
            key = (r["follower"], r["path"], r["status"], r.get("failure"))
            if r["status"] == "refused" and key in seen:
                continue
            seen.add(key)
            why = (r.get("failure") or "the lap was not finished within the run").replace("|", "/")
            cond = "all" if r["status"] == "refused" else r["condition"]
            lines.append(f"| {label(r['follower'])} | {r['path']} | {cond} | {r['status']} | {why} |")
    else:
        lines.append("None.")
    lines += ["", "Every run: `runs.csv`, `results.json`; time series: `series/`."]
    path.write_text("\n".join(lines) + "\n")
    return path
