"""A campaign file's figure: each follower's mean distance to the path per condition (path and wind),
bars the mean over the seeds, parameter values and start offsets of the runs that completed, whiskers
their min-max."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from tools.plots.style import colour, label, save
from tools.sweep_results import table


def distance_by_condition(out: Path, summary: dict) -> Path | None:
    followers = summary["followers"]
    conditions, cells = table(summary["rows"], followers)
    if not conditions:
        return None
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(conditions) * max(1, len(followers)) / 2 + 2.0), 4.2))
    width = 0.8 / max(len(followers), 1)
    x = np.arange(len(conditions))
    for j, f in enumerate(followers):
        means = [cells[c][f]["mean_distance_m"] for c in conditions]
        lo = [m - cells[c][f]["range"][0] if m is not None else 0.0 for c, m in zip(conditions, means)]
        hi = [cells[c][f]["range"][1] - m if m is not None else 0.0 for c, m in zip(conditions, means)]
        pos = x - 0.4 + width * (j + 0.5)
        ax.bar(pos, [np.nan if m is None else m for m in means], width * 0.92, yerr=[lo, hi], capsize=3,
               color=colour(f), edgecolor="0.2", linewidth=0.5, label=label(f))
        for p, c in zip(pos, conditions):
            e = cells[c][f]
            if e["runs"] and e["completed"] < e["runs"]:  # some runs did not complete: say how many did
                ax.annotate(f"{e['completed']}/{e['runs']}", (p, 0), xycoords=("data", "axes fraction"),
                            ha="center", va="bottom", fontsize=7, color="firebrick")
    finite = [v for c in conditions for f in followers
              if (v := cells[c][f]["mean_distance_m"]) is not None and v > 0 and math.isfinite(v)]
    if finite and max(finite) / min(finite) > 20:
        ax.set_yscale("log")
    ax.set_xticks(x, conditions, fontsize=8, rotation=15 if len(conditions) > 3 else 0)
    ax.set_ylabel("mean distance to the path (m)")
    ax.set_title(f"Campaign {summary['campaign']}: mean over seeds and parameters (whiskers: min–max)", fontsize=9)
    ax.legend(fontsize=8, frameon=False)
    ax.grid(axis="y", alpha=0.3, which="both")
    fig.tight_layout()
    return save(fig, out)
