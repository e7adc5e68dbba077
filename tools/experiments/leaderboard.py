"""**leaderboard** (issue 7 §5): every registered follower — the survey's four, the others quadpath
builds on ``guidance.api``, and any installed plugin's — on every built-in path, steady and in the
paper's time-varying wind over several seeds; each run one lap from hover at the path start, facing
along it, with the follower's own (one, documented) parameter set.  The report ranks them.

A follower that refuses a path (Feedback Linearisation flies only a helix about the z axis) is not
flown there: the refusal is its result.  Everything is measured from the truth log as for
``quadpath fly``: mean and max distance to the path, mean |yaw error| to the tangent, lap time, control
effort (eq. 49) and the follower's compute time per call.  Layout of ``--out DIR``::

    DIR/leaderboard/results.json     every run and the ranking
    DIR/leaderboard/runs.csv         one row per run (follower, path, condition, metrics, status)
    DIR/leaderboard/report.md        the ranked tables
    DIR/leaderboard/*.png            path vs flown track (small multiples), the ranking chart
    DIR/leaderboard/series/<run>.csv per-run time series
"""

from __future__ import annotations

import csv
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from guidance.followers.base import FollowerError
from guidance.parameters import ParameterError
from guidance.registry import FOLLOWER_GROUP, build_path, entries, follower_class
from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.frames import flip, flip_yaw
from tools.campaign import RunSpec
from tools.experiments.base import Campaign, Context, failed_figure
from tools.runner import Job, Runner, RunOutcome

PATHS = ("helix", "line", "circle", "lemniscate", "waypoints")  # every built-in path with defaults
WIND_SEEDS = (1, 2)  # the paper's wind model (§5.4), one history per seed, the same for every follower
#: a run lasts one lap at this speed, plus a margin: slower than every follower's V_path-scaled speed
SLOWEST_LAP_SPEED_MPS = 0.42
RUN_MARGIN_S = 3.0
METRICS = ("mean_distance_m", "max_distance_m", "mean_abs_yaw_error_deg", "lap_time_s", "mean_speed_mps",
           "control_effort")
CSV_COLUMNS = ("run", "follower", "path", "condition", "seed", "status", *METRICS, "compute_us_mean", "failure")


@dataclass(frozen=True)
class Condition:
    name: str  # "steady", "wind seed k" (the paper's wind) or "<model> seed k"
    wind: dict | None
    seed: int | None

    @classmethod
    def all(cls, seeds: tuple[int, ...], wind: str = "paper") -> list[Condition]:
        label = "wind" if wind == "paper" else wind
        return [cls("steady", None, None)] + [cls(f"{label} seed {s}", {"model": wind, "seed": s}, s) for s in seeds]


def course_of(path: str):
    return build_path(path).for_laps(1.0)


def hover_start(course) -> tuple[tuple[float, float, float], float]:
    """(NED position, NED yaw deg): in hover at the course's start, facing along it."""
    g0 = course.gamma_start
    return flip(*course.point(g0)), math.degrees(flip_yaw(course.heading(g0)))


def lap_metrics(outcome: RunOutcome) -> tuple[str, dict]:
    """(status, metrics over the lap): "ok" with the lap's metrics; "incomplete" with those of what
    was flown when the run ended before the lap did; "failed" when the follower failed the run."""
    if outcome.track is None or len(outcome.track) < 2:
        return "failed", {}
    track = outcome.track
    laps = track.laps(track.path.lap_gamma, 1.0)
    if laps:
        return ("ok" if outcome.ok else "failed"), laps[0]
    whole = track.segment(0, len(track))
    whole["lap_time_s"] = None
    return ("incomplete" if outcome.ok else "failed"), whole


class LeaderboardCampaign(Campaign):
    name = "leaderboard"
    title = "Leaderboard: every follower on every path, steady and in the paper's wind"

    def __init__(self, paths: tuple[str, ...] = PATHS, seeds: tuple[int, ...] = WIND_SEEDS, wind: str = "paper"):
        self.paths = tuple(paths)
        self.conditions = Condition.all(tuple(seeds), wind)
        if wind != "paper":
            self.title = f"Leaderboard: every follower on every path, steady and in the wind {wind}"
        self.refused: list[dict] = []

    def jobs(self, ctx: Context, out: Path) -> list[Job]:
        airframe = load_airframe()
        jobs, self.refused = [], []
        for path in self.paths:
            course = course_of(path)
            position, yaw = hover_start(course)
            lap_m = course.arc_length(course.gamma_start, course.gamma_start + course.lap_gamma)
            duration = lap_m / SLOWEST_LAP_SPEED_MPS + RUN_MARGIN_S
            for follower in ctx.followers:
                try:  # the follower's own refusal of this path, found here instead of in a stack
                    follower_class(follower)(course, {}, airframe)
                except (FollowerError, ParameterError) as why:
                    self.refused += [{"follower": follower, "path": path, "condition": c.name, "seed": c.seed,
                                      "status": "refused", "failure": str(why)} for c in self.conditions]
                    continue
                for c in self.conditions:
                    tag = f"lb-{follower.replace(':', '-')}-{path}-{c.name.replace(' ', '').replace(':', '-')}"
                    spec = RunSpec(name=tag, follower=follower, position_ned=position, yaw_deg=yaw,
                                   duration_s=duration, wind=c.wind, path=course.describe())
                    jobs.append(Job(self.name, follower, c.name, c.seed, spec, out / "runs" / tag, group=path))
        return jobs

    def key_figure(self, ctx: Context, outcome: RunOutcome) -> str:
        status, m = lap_metrics(outcome)
        if status == "failed":
            return failed_figure(outcome.failure)
        figure = f"{outcome.job.group}: d {m.get('mean_distance_m', math.nan):.3f} m"
        return figure + (" (lap not finished)" if status == "incomplete" else "")

    def analyse(self, ctx: Context, out: Path, outcomes: list[RunOutcome], runs: list[dict]) -> dict:
        rows = []
        for run, o in zip(runs, outcomes):
            status, m = lap_metrics(o)
            row = {"run": o.job.name, "follower": o.job.follower, "path": o.job.group, "condition": o.job.condition,
                   "seed": o.job.value, "status": status, **{k: m.get(k) for k in METRICS},
                   "compute_us_mean": o.record.compute.mean_us if o.record else None, "failure": o.failure}
            run["leaderboard"] = row
            rows.append(row)
        rows += [{"run": None, **r} for r in self.refused]
        write_runs_csv(out / "runs.csv", rows)
        ranking = rank(rows, ctx.followers)
        figures = draw(out, outcomes, ranking, self.paths)
        return {"paths": list(self.paths), "conditions": [c.name for c in self.conditions],
                "rows": rows, "ranking": ranking, "figures": [p.name for p in figures]}


def write_runs_csv(path: Path, rows: list[dict], columns: tuple[str, ...] = CSV_COLUMNS) -> None:
    """One row per run, ``columns`` of each (a missing value an empty cell)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})


def _mean(values) -> float | None:
    vals = [v for v in values if isinstance(v, (int, float)) and math.isfinite(v)]
    return float(np.mean(vals)) if vals else None


def rank(rows: list[dict], followers: list[str]) -> list[dict]:
    """One entry per follower, best first: most runs completed, then the smallest mean distance over
    its completed runs (then yaw error).  Failures and refusals count against completion."""
    out = []
    for f in followers:
        mine = [r for r in rows if r["follower"] == f]
        done = [r for r in mine if r["status"] == "ok"]
        out.append({
            "follower": f, "runs": len(mine), "completed": len(done),
            "incomplete": sum(r["status"] == "incomplete" for r in mine),
            "failed": sum(r["status"] == "failed" for r in mine),
            "refused": sum(r["status"] == "refused" for r in mine),
            **{k: _mean(r[k] for r in done) for k in METRICS},
            "compute_us_mean": _mean(r.get("compute_us_mean") for r in done),
            "worst_distance_m": max((r["max_distance_m"] for r in done if r["max_distance_m"] is not None),
                                    default=None),
            "paths_completed": sorted({r["path"] for r in done}),
        })

    def key(e):
        d = e["mean_distance_m"]
        return (-e["completed"], math.inf if d is None else d, e["mean_abs_yaw_error_deg"] or math.inf)

    out.sort(key=key)
    for place, e in enumerate(out, 1):
        e["place"] = place
    return out


def draw(out: Path, outcomes: list[RunOutcome], ranking: list[dict], paths: tuple[str, ...]) -> list[Path]:
    from tools.plots import leaderboard as figures  # matplotlib only when a campaign draws

    steady = {(o.job.follower, o.job.group): o for o in outcomes
              if o.job.condition == "steady" and o.track is not None}
    courses = {p: course_of(p) for p in paths}
    order = [e["follower"] for e in ranking]
    return [figures.tracks_grid(out / "leaderboard_tracks.png", order, courses,
                                {k: o.track.position for k, o in steady.items()}),
            figures.ranking_chart(out / "leaderboard_ranking.png", ranking)]


def run_leaderboard(out: Path, followers: list[str] | None = None, jobs: int = 2, log_level: str = "WARNING",
                    campaign: LeaderboardCampaign | None = None, sensors: str = "ideal",
                    scheduler: str | None = None) -> dict:
    """Fly the leaderboard into ``out/leaderboard``; return its results."""
    followers = list(followers or entries(FOLLOWER_GROUP))
    for f in followers:
        follower_class(f)  # an unknown name fails here, before any stack starts
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    campaign = campaign or LeaderboardCampaign()
    t0 = time.perf_counter()
    print(f"leaderboard: {len(followers)} followers × {len(campaign.paths)} paths × "
          f"{len(campaign.conditions)} conditions", file=sys.stderr, flush=True)
    with Runner(out / "stacks", jobs, log_level, sensors, scheduler) as pool:
        results = campaign.run(Context(out, followers, pool))
    results["total_wall_time_s"] = time.perf_counter() - t0  # with the stacks' start and stop
    from tools.report.leaderboard import write_leaderboard_report

    write_leaderboard_report(out / campaign.name / "report.md", results)
    return results
