"""**steady** (§5.2, Table 6, Fig. 7): each follower from hover at the path start, facing along the
path, for two laps; the second lap is measured (lap time, mean distance, mean |yaw error|, mean
speed) and each follower's computation time per call is benchmarked (normalised to 3D-NLGL = 1)."""

from __future__ import annotations

import numpy as np

from tools.bench import computational_effort
from tools.experiments.base import (
    HELIX,
    HELIX_RADIUS_M,
    PATH_START,
    TANGENT_YAW_DEG,
    Campaign,
    failed_figure,
    hover_spec,
)
from tools.metrics import PAPER_TABLE6, Track
from tools.runner import Job, RunOutcome

STEADY_LAPS = 2  # Table 6 is "one lap in steady state": fly two, measure the second
STEADY_DURATION_S = 90.0  # two laps take 75-82 s; the rest is margin for a slow follower
TABLE6_KEYS = ("lap_time_s", "mean_distance_m", "mean_abs_yaw_error_deg", "mean_speed_mps", "max_distance_m",
               "mean_yaw_error_deg", "mean_radial_offset_m", "control_effort")


def last_lap_slice(track: Track, laps: int) -> tuple[int, int] | None:
    """Samples [i0, i1) of lap ``laps`` counted from the path start, as ``Track.laps`` counts them."""
    start, lap = track.path.gamma_start, track.path.lap_gamma
    i0 = 0 if laps == 1 else track.index_at_gamma(start + (laps - 1) * lap)
    i1 = track.index_at_gamma(start + laps * lap)
    return None if i0 is None or i1 is None else (i0, i1)


def mean_radial_offset(track: Track, i0: int, i1: int) -> float:
    """Mean of ρ − A over samples [i0, i1): negative inside the helix."""
    xy = track.position[i0:i1, :2]
    return float(np.mean(np.hypot(xy[:, 0], xy[:, 1]) - HELIX_RADIUS_M))


def steady_row(outcome: RunOutcome) -> dict:
    """Table 6's columns (and a few more) over the measured lap of a steady run."""
    if not outcome.ok:
        return {"failure": outcome.failure}
    window = last_lap_slice(outcome.track, STEADY_LAPS)
    if window is None:
        return {"failure": f"fewer than {STEADY_LAPS} laps in {outcome.job.spec.duration_s:g} s"}
    i0, i1 = window
    row = outcome.track.segment(i0, i1)
    row["mean_radial_offset_m"] = mean_radial_offset(outcome.track, i0, i1)
    row["compute_us_in_flight"] = outcome.record.compute.mean_us
    row["window"] = [i0, i1]
    return row


def lap_figure(row: dict) -> str:
    """A progress line's key figure for a steady lap (``steady_row``)."""
    if "failure" in row:
        return failed_figure(row["failure"])
    return f"lap {row['lap_time_s']:.2f} s, d {row['mean_distance_m']:.2g} m"


class SteadyCampaign(Campaign):
    name = "steady"
    title = "Steady state: one lap after one lap of settling (§5.2, Table 6, Fig. 7)"

    def jobs(self, ctx, out):
        return [Job(self.name, f, "path start, hover", None,
                    hover_spec(f"steady-{f}", f, PATH_START, TANGENT_YAW_DEG, STEADY_DURATION_S), out / "runs" / f)
                for f in ctx.followers]

    def key_figure(self, ctx, outcome):
        return lap_figure(steady_row(outcome))

    def analyse(self, ctx, out, outcomes, runs):
        rows = {o.job.follower: steady_row(o) for o in outcomes}
        for run, o in zip(runs, outcomes):
            run["steady"] = rows[o.job.follower]
        effort = computational_effort(outcomes, rows)
        table = {}
        for f, row in rows.items():
            ours = {k: row.get(k) for k in TABLE6_KEYS}
            ours["computational_effort"] = effort["followers"].get(f, {}).get("normalised")
            table[f] = {"ours": ours, "paper": PAPER_TABLE6.get(f)}
        figures = self.figures(out, outcomes, rows, table)
        return {"table6": table, "computational_effort": effort, "measured_lap": STEADY_LAPS,
                "duration_s": STEADY_DURATION_S, "figures": [p.name for p in figures if p]}

    @staticmethod
    def figures(out, outcomes, rows, table) -> list:
        from tools import plots  # matplotlib only when a campaign draws

        figures = []
        by_f = {o.job.follower: o for o in outcomes if o.ok and "window" in rows[o.job.follower]}
        lap_one = "nlgl" if "nlgl" in by_f else next(iter(by_f), None)
        if lap_one:
            o = by_f[lap_one]
            i0, i1 = rows[lap_one]["window"]
            figures.append(plots.steady_lap(out / "fig07_steady_lap_3d.png", HELIX, lap_one,
                                            o.track.position[i0:i1], o.track.gamma[i0:i1], o.track.distance[i0:i1]))
        if by_f:
            figures.append(plots.distance_time(
                out / "steady_distance.png", "Distance to the path from hover at the path start",
                [(f, o.t, o.track.distance) for f, o in by_f.items()],
                spans={f: (o.t[rows[f]["window"][0]], o.t[rows[f]["window"][1] - 1]) for f, o in by_f.items()}))
            figures.append(plots.table_comparison(
                out / "table6_comparison.png", "Table 6: ours beside the paper's",
                {f: v["ours"] for f, v in table.items()}, {f: v["paper"] for f, v in table.items()},
                [("lap_time_s", "lap time (s)", False), ("mean_distance_m", "mean distance (m)", True),
                 ("mean_abs_yaw_error_deg", "mean |yaw error| (deg)", False),
                 ("mean_speed_mps", "mean speed (m/s)", False),
                 ("computational_effort", "computational effort (NLGL = 1)", True)]))
        return figures
