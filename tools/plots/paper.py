"""The paper's campaigns' figures: Figs 7–14, the Table 6/7 comparisons and the evidence runs.

Everything is in the paper's frame (x, y, z up), metres, seconds; every function writes one PNG and
returns its path."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Patch

from tools.plots.style import PATH_COLOUR, colour, label
from tools.plots.style import auto_log as _auto_log
from tools.plots.style import save as _save
from tools.plots.style import values as _values

PAPER_HATCH = "//"
WIND_PLOT_FLOOR_M = 1e-3
PAPER_WIND_HEADING_DEG = (math.degrees(math.pi / 8.0), math.degrees(3.0 * math.pi / 8.0))  # §5.4

# --- 3-D trajectories -----------------------------------------------------------------------------
@dataclass
class Trajectory:
    follower: str
    position: np.ndarray  # (n, 3) paper frame
    converged_index: int | None  # eq. (47)'s t_conv as a sample, None if never (or not asked)


def _path_points(path, gamma_end: float, samples_per_rad: int = 40) -> np.ndarray:
    g = np.linspace(path.gamma_start, min(gamma_end, path.gamma_end),
                    max(2, int((gamma_end - path.gamma_start) * samples_per_rad)))
    return path.points(g)


def _equal_3d(ax, points: np.ndarray) -> None:
    lo, hi = points.min(axis=0), points.max(axis=0)
    span = np.maximum(hi - lo, 1e-3)
    ax.set_box_aspect(tuple(span))


def trajectory_3d(out: Path, title: str, path, trajectories: list[Trajectory],
                  gamma_end: float | None = None, convergence: bool = True) -> Path:
    """Figs 9, 10, 12, 13: the path and each follower's trajectory; with ``convergence``, a circle at
    each convergence sample, solid before and dotted after (the paper's convention)."""
    fig = plt.figure(figsize=(8.5, 8))
    ax = fig.add_subplot(projection="3d")
    reached = max((_reached_gamma(path, t.position) for t in trajectories), default=path.gamma_start)
    pts = _path_points(path, gamma_end if gamma_end is not None else reached + 0.3)
    ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], color=PATH_COLOUR, lw=1.0, ls="--", label="desired path (eq. 44)")
    everything = [pts]
    for tr in trajectories:
        p, k, c = tr.position, tr.converged_index, colour(tr.follower)
        everything.append(p)
        if k is None:
            ax.plot(p[:, 0], p[:, 1], p[:, 2], color=c, lw=1.4,
                    label=label(tr.follower) + (" (not converged)" if convergence else ""))
        else:
            ax.plot(p[:k + 1, 0], p[:k + 1, 1], p[:k + 1, 2], color=c, lw=1.6, label=label(tr.follower))
            ax.plot(p[k:, 0], p[k:, 1], p[k:, 2], color=c, lw=1.2, ls=":")
            ax.scatter([p[k, 0]], [p[k, 1]], [p[k, 2]], s=60, facecolors="none", edgecolors=c, linewidths=1.8,
                       depthshade=False)
        ax.scatter([p[0, 0]], [p[0, 1]], [p[0, 2]], s=18, color=c, marker="s", depthshade=False)
    _equal_3d(ax, np.vstack(everything))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    ax.view_init(elev=22, azim=-60)
    return _save(fig, out)


def _reached_gamma(path, position: np.ndarray) -> float:
    """γ of the path point nearest the last position (only to size the drawn path)."""
    g = np.linspace(path.gamma_start, path.gamma_end, 4000)
    d = np.linalg.norm(path.points(g) - position[-1], axis=1)
    return float(g[np.argmin(d)])


def steady_lap(out: Path, path, follower: str, position: np.ndarray, gamma: np.ndarray,
               distance: np.ndarray) -> Path:
    """Fig. 7: one steady lap in 3-D, and its distance to the path along the lap (the 3-D view cannot
    show a 2 cm error on a 3 m helix)."""
    fig = plt.figure(figsize=(13, 6))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    pts = _path_points(path, float(gamma[-1]) + 0.05)
    pts = pts[np.searchsorted(np.linspace(path.gamma_start, float(gamma[-1]) + 0.05, len(pts)), gamma[0]):]
    ax.plot(pts[:, 0], pts[:, 1], pts[:, 2], color=PATH_COLOUR, lw=1.0, ls="--", label="desired path (eq. 44)")
    ax.plot(position[:, 0], position[:, 1], position[:, 2], color=colour(follower), lw=1.6,
            label=f"{label(follower)}, measured lap")
    _equal_3d(ax, np.vstack((pts, position)))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(f"Fig. 7: one steady lap of the helix, {label(follower)}", fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.plot(gamma, distance * 100.0, color=colour(follower), lw=1.4)
    ax2.axhline(float(np.mean(distance)) * 100.0, color=colour(follower), ls="--", lw=1.0,
                label=f"mean {np.mean(distance) * 100:.2f} cm")
    ax2.set_xlabel("γ at the closest point (rad)")
    ax2.set_ylabel("distance to the path (cm)")
    ax2.set_title("Distance to the path over the same lap", fontsize=10)
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    return _save(fig, out)


# --- time series ----------------------------------------------------------------------------------
def distance_time(out: Path, title: str, series: list[tuple[str, np.ndarray, np.ndarray]],
                  thresholds: dict[str, float] | None = None, spans: dict[str, tuple[float, float]] | None = None,
                  log: bool = True) -> Path:
    """Distance to the path against time, one line per follower (log scale: errors span µm to m)."""
    fig, ax = plt.subplots(figsize=(10, 4.8))
    for follower, t, d in series:
        floor = np.maximum(d, 1e-9) if log else d
        ax.plot(t, floor, color=colour(follower), lw=1.2, label=label(follower))
        if thresholds and follower in thresholds:
            ax.axhline(thresholds[follower], color=colour(follower), ls="--", lw=0.9, alpha=0.8)
        if spans and follower in spans:
            lo, hi = spans[follower]
            ax.axvspan(lo, hi, color=colour(follower), alpha=0.06)
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("time from the start of the run (s)")
    ax.set_ylabel("distance to the path (m)")
    ax.set_title(title + ("; shaded: the measured lap" if spans else ""), fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=len(series))
    return _save(fig, out)


INDICATOR_PANELS = (
    ("t_conv_s", "convergence time t_conv (s), eq. (47)", False),
    ("d_int_m_s", "accumulated distance d_int (m s), eq. (48)", False),
    ("c_eff_pct_per_s", "control effort c_eff (%/s), eq. (49)", True),
    ("gamma_conv_rad", "convergence position γ_conv (rad = arc / A), eq. (50)", False),
)


def indicator_panels(out: Path, title: str, xlabel: str,
                     data: dict[str, tuple[list[float], list[dict | None]]]) -> Path:
    """Figs 8 and 11: the four indicators against the initial condition, one line per follower.
    Runs that never converge (or failed) have no indicator: a cross on the x axis marks them."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), sharex=True)
    for ax, (key, name, may_log) in zip(axes.flat, INDICATOR_PANELS):
        everything = []
        for follower, (xs, indicators) in data.items():
            y = _values(indicators, key)
            everything.append(y)
            ax.plot(xs, y, "o-", color=colour(follower), lw=1.3, ms=4, label=label(follower))
            missing = [x for x, i in zip(xs, indicators) if not i or not i.get("converged")]
            if missing:
                ax.plot(missing, np.zeros(len(missing)), "x", color=colour(follower), ms=9, mew=2,
                        transform=ax.get_xaxis_transform(), clip_on=False)
        if may_log and everything:
            _auto_log(ax, np.concatenate(everything))
        ax.set_ylabel(name, fontsize=9)
        ax.grid(alpha=0.3, which="both")
    for ax in axes[1]:
        ax.set_xlabel(xlabel)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title + "\n× on the axis: not converged within the run", fontsize=11)
    return _save(fig, out)


def wind_figure(out: Path, t: np.ndarray, wind_ne: np.ndarray, series: list[tuple[str, np.ndarray, np.ndarray]],
                seed: int, anywhere: list[tuple[str, np.ndarray, np.ndarray]] = ()) -> Path:
    """Fig. 14: the wind's magnitude and direction, and each follower's distance to the path (solid:
    to the forward-only closest point, as the followers and Table 7 measure it; dashed, where given:
    to the nearest point of the whole path).  Log scale: the followers differ by decades."""
    fig, axes = plt.subplots(3, 1, figsize=(10, 9), sharex=True, gridspec_kw={"height_ratios": (1, 1, 2)})
    magnitude = np.hypot(wind_ne[:, 0], wind_ne[:, 1])
    heading = np.degrees(np.arctan2(wind_ne[:, 1], wind_ne[:, 0]))
    axes[0].plot(t, magnitude, color="black", lw=1.3)
    axes[0].set_ylabel("wind force (N)")
    axes[0].set_title(f"Fig. 14: the paper's wind (seed {seed}) and the distance to the path", fontsize=10)
    axes[1].plot(t, heading, color="black", lw=1.3)
    axes[1].set_ylabel("direction (deg,\nfrom north to east)")
    axes[1].axhspan(*PAPER_WIND_HEADING_DEG, color="0.85", alpha=0.5, label="the paper's range, π/8 to 3π/8")
    axes[1].legend(fontsize=8, loc="lower right")
    axes[1].set_ylim(0.0, 90.0)
    axes[0].set_ylim(0.0, None)
    for follower, ts, d in series:
        axes[2].plot(ts, np.maximum(d, 1e-6), color=colour(follower), lw=1.2, label=label(follower))
    for follower, ts, d in anywhere:
        axes[2].plot(ts, np.maximum(d, 1e-6), color=colour(follower), lw=1.0, ls="--",
                     label=f"{label(follower)}, nearest point of the whole path")
    axes[2].set_yscale("log")
    axes[2].set_ylim(WIND_PLOT_FLOOR_M, None)  # the start (d = 0) would stretch the axis over decades of nothing
    axes[2].set_ylabel("distance to the path (m)")
    axes[2].set_xlabel("time (s)")
    axes[2].legend(fontsize=8, ncol=2, loc="lower center")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    return _save(fig, out)


# --- tables as bars -------------------------------------------------------------------------------
def table_comparison(out: Path, title: str, ours: dict[str, dict], paper: dict[str, dict],
                     metrics: list[tuple]) -> Path:
    """Ours (solid) beside the paper's (hatched), one panel per column of the table: ``metrics`` are
    (key, title, log scale[, the paper's key when it differs])."""
    followers = [f for f in ours if ours[f]]
    cols = 2 if len(metrics) == 4 else min(len(metrics), 3)
    rows = math.ceil(len(metrics) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 3.8 * rows), squeeze=False)
    x = np.arange(len(followers))
    for ax, (key, name, log, *paper_key) in zip(axes.flat, metrics):
        mine = _values([ours[f] for f in followers], key)
        theirs = _values([paper.get(f) or {} for f in followers], paper_key[0] if paper_key else key)
        for i, f in enumerate(followers):
            for dx, v, style in ((-0.2, mine[i], {"color": colour(f), "label": "ours" if i == 0 else None}),
                                 (0.2, theirs[i], {"color": "white", "edgecolor": colour(f), "hatch": PAPER_HATCH,
                                                   "label": "paper" if i == 0 else None})):
                ax.bar(x[i] + dx, v, 0.4, **style)
                if math.isfinite(v):
                    ax.annotate(f"{v:.3g}", (x[i] + dx, v), ha="center", va="bottom", fontsize=7,
                                xytext=(0, 1), textcoords="offset points")
        if log:
            ax.set_yscale("log")
        ax.set_xticks(x, [label(f).replace(" ", "\n", 1) for f in followers], fontsize=8)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3, axis="y", which="both")
    for ax in list(axes.flat)[len(metrics):]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title + " (solid: ours, hatched: paper)", fontsize=11)
    fig.tight_layout()
    return _save(fig, out)


def drag_evidence(out: Path, baseline: dict[str, dict], drag: dict[str, dict], paper: dict[str, dict],
                  drag_n_per_mps: float, printed_drag: dict[str, dict] | None = None) -> Path:
    """Steady lap without drag, with a small linear body drag, with the drag and the printed readings
    (where there is one), and the paper's Table 6."""
    followers = [f for f in drag if f in baseline]
    printed_drag = printed_drag or {}
    metrics = (("lap_time_s", "lap time (s)", False), ("mean_speed_mps", "mean speed (m/s)", False),
               ("mean_distance_m", "mean distance (m)", True),
               ("mean_abs_yaw_error_deg", "mean |yaw error| (deg)", False))
    bars = [("ours, no drag", baseline, {"alpha": 0.4}),
            (f"ours, drag {drag_n_per_mps:g} N/(m/s)", drag, {}),
            ("ours, drag + printed reading (errata 3, 11)", printed_drag, {"edgecolor": "black", "hatch": ".."}),
            ("paper (Table 6)", paper, {"fill": False, "hatch": PAPER_HATCH})]
    width = 0.8 / len(bars)
    fig, axes = plt.subplots(2, 2, figsize=(13, 8))
    x = np.arange(len(followers))
    for ax, (key, name, log) in zip(axes.flat, metrics):
        shown = []
        for j, (_label, rows, style) in enumerate(bars):
            for i, f in enumerate(followers):
                if f not in rows:
                    continue
                v = _values([rows[f]], key)[0]
                shown.append(v)
                kw = {"color": colour(f), **style}
                if style.get("fill") is False:
                    kw = {"edgecolor": colour(f), "fill": False, "hatch": PAPER_HATCH}
                ax.bar(x[i] + (j - (len(bars) - 1) / 2) * width, v, width, **kw)
        if log:
            ax.set_yscale("log")
        elif key in ("lap_time_s", "mean_speed_mps"):  # the differences are a few per cent: zoom in
            finite = np.array([v for v in shown if math.isfinite(v)])
            if len(finite):
                ax.set_ylim(finite.min() * 0.9, finite.max() * 1.04)
        ax.set_xticks(x, [label(f).replace(" ", "\n", 1) for f in followers], fontsize=8)
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3, axis="y", which="both")
    # legend swatches in neutral grey: the colours are the followers'
    swatches = [Patch(facecolor="0.55", alpha=0.4, label=bars[0][0]), Patch(facecolor="0.55", label=bars[1][0]),
                Patch(facecolor="0.55", edgecolor="black", hatch="..", label=bars[2][0]),
                Patch(fill=False, edgecolor="0.3", hatch=PAPER_HATCH, label=bars[3][0])]
    fig.legend(handles=swatches, loc="lower center", ncol=len(bars), fontsize=8, bbox_to_anchor=(0.5, -0.02))
    fig.suptitle("Evidence (errata 3, 7, 11, 14): a small linear body drag and the printed readings against the "
                 "paper's steady lap", fontsize=11)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return _save(fig, out)


def lookahead_sweep(out: Path, sweep: dict[str, dict[str, dict]], paper: dict[str, dict],
                    table4: dict[str, float]) -> Path:
    """Steady lap of the geometric followers against L (NLGL) or δ (CC); stars: the paper's value
    at Table 4's 0.59 m."""
    metrics = (("mean_distance_m", "mean distance (m)"), ("mean_abs_yaw_error_deg", "mean |yaw error| (deg)"),
               ("lap_time_s", "lap time (s)"))
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    for ax, (key, name) in zip(axes, metrics):
        for f, points in sweep.items():
            xs = np.array([float(v) for v in points])
            ys = _values(list(points.values()), key)
            unstable = np.array([bool(p.get("unstable")) for p in points.values()])
            ax.plot(xs[~unstable], ys[~unstable], "o-", color=colour(f), lw=1.3,
                    label=label(f) + (" (L)" if f == "nlgl" else " (δ)"))
            if unstable.any():
                ax.plot(xs[unstable], ys[unstable], "o", mfc="white", color=colour(f), ms=7,
                        label=f"{label(f)}: < 2 laps in 90 s, second half of the run")
            p = (paper.get(f) or {}).get(key)
            if p is not None and f in table4:
                ax.plot([table4[f]], [p], "*", color=colour(f), ms=13, mec="black", mew=0.6,
                        label=f"paper, {label(f)}")
        ax.set_xlabel("L or δ (m)")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[0].set_yscale("log")
    fig.suptitle("Evidence: the geometric followers' steady lap against their one parameter (no drag); "
                 "hollow: the loop oscillates instead of settling", fontsize=11)
    fig.tight_layout()
    return _save(fig, out)
