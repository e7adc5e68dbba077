"""The leaderboard's figures: every follower's steady lap on every path (small multiples, top view and
height), and the ranking (mean distance per follower, with its failures)."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from tools.formatting import distance
from tools.plots.style import PATH_COLOUR, colour, label, save

PANEL_IN = 2.4  # inches per small-multiple panel


def tracks_grid(out: Path, followers: list[str], courses: dict, tracks: dict[tuple[str, str], np.ndarray]) -> Path:
    """Rows: followers (ranked); columns: paths.  Each panel: the path from above (grey, dashed) and the
    steady lap flown (the follower's colour), equal axes; an empty panel says why nothing flew."""
    paths = list(courses)
    fig, axes = plt.subplots(len(followers), len(paths), figsize=(PANEL_IN * len(paths), PANEL_IN * len(followers)),
                             squeeze=False)
    for j, name in enumerate(paths):
        course = courses[name]
        g = np.linspace(course.gamma_start, course.gamma_start + course.lap_gamma, 600)
        pts = course.points(g)
        for i, f in enumerate(followers):
            ax = axes[i, j]
            ax.plot(pts[:, 0], pts[:, 1], color=PATH_COLOUR, lw=1.0, ls="--")
            track = tracks.get((f, name))
            if track is not None:
                ax.plot(track[:, 0], track[:, 1], color=colour(f), lw=1.1)
            else:
                ax.text(0.5, 0.5, "not flown", transform=ax.transAxes, ha="center", va="center", fontsize=8,
                        color="0.4")
            ax.set_aspect("equal", adjustable="datalim")
            ax.tick_params(labelsize=6)
            if i == 0:
                ax.set_title(name, fontsize=9)
            if j == 0:
                ax.set_ylabel(label(f), fontsize=8)
    fig.suptitle("Steady lap, seen from above: the path (dashed) and the track flown (x north, y west, m)",
                 fontsize=10)
    fig.tight_layout()
    return save(fig, out)


def ranking_chart(out: Path, ranking: list[dict]) -> Path:
    """Mean distance over the completed runs (log scale), best at the top, each bar labelled with the
    runs completed out of those tried and what happened to the others."""
    fig, ax = plt.subplots(figsize=(8.5, 0.55 * len(ranking) + 1.6))
    y = np.arange(len(ranking))[::-1]
    for yi, e in zip(y, ranking):
        d = e["mean_distance_m"]
        value = d if isinstance(d, (int, float)) and math.isfinite(d) and d > 0 else np.nan
        ax.barh(yi, value, color=colour(e["follower"]), alpha=0.85)
        note = f"{e['completed']}/{e['runs']} completed"
        others = [f"{e[k]} {k}" for k in ("incomplete", "failed", "refused") if e[k]]
        if others:
            note += " (" + ", ".join(others) + ")"
        ax.annotate(f"{distance(d)} · {note}" if math.isfinite(value) else note,
                    (value if math.isfinite(value) else 1e-3, yi), xytext=(4, 0), textcoords="offset points",
                    va="center", fontsize=8)
    ax.set_yticks(y, [f"{e['place']}. {label(e['follower'])}" for e in ranking], fontsize=9)
    ax.set_xscale("log")
    ax.set_xlabel("mean distance to the path over the completed laps (m, log scale)")
    ax.set_title("Leaderboard: completed runs first, then the mean distance", fontsize=10)
    ax.grid(alpha=0.3, axis="x", which="both")
    lo = min((e["mean_distance_m"] for e in ranking if e["mean_distance_m"]), default=1e-3)
    hi = max((e["mean_distance_m"] for e in ranking if e["mean_distance_m"]), default=1.0)
    ax.set_xlim(lo / 3.0, hi * 30.0)  # room for the labels
    return save(fig, out)
