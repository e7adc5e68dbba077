"""A campaign's results as a table: the mean distance per condition (path, wind, airframe, sensors) and
follower, over the runs that flew; the report and the figure read the same cells."""

from __future__ import annotations

import numpy as np


def table(rows: list[dict], followers: list[str]) -> tuple[list[str], dict]:
    """(conditions in order, {condition: {follower: {mean_distance_m, completed, runs}}}) over the
    runs that flew, the mean over seeds, parameters and start offsets."""
    conditions = list(dict.fromkeys(condition_of(r) for r in rows))
    out: dict[str, dict] = {c: {} for c in conditions}
    for c in conditions:
        for f in followers:
            mine = [r for r in rows if r["follower"] == f and condition_of(r) == c and r["status"] != "refused"]
            done = [r["mean_distance_m"] for r in mine if r["status"] == "ok" and r.get("mean_distance_m") is not None]
            out[c][f] = {"runs": len(mine), "completed": len(done),
                         "mean_distance_m": float(np.mean(done)) if done else None,
                         "range": [float(min(done)), float(max(done))] if done else None}
    return conditions, out


def condition_of(row: dict) -> str:
    extra = [] if row.get("airframe") in (None, "table5") else [row["airframe"]]
    extra += [] if row.get("sensors") in (None, "ideal") else [row["sensors"]]
    return ", ".join([f"{row['path']}", f"wind {row['wind']}", *extra])
