"""What every campaign shares: the paper's path and start, the campaign template, the context a
campaign runs in, and each run's output (its CSV series and its entry in results.json).

Frames: runs are specified in NED (``RunSpec``); everything measured is in the paper's frame,
(x, y, z) = (north, −east, −down), ψ_paper = −yaw_NED.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from guidance.paths import Helix
from quadpath_interfaces.frames import flip, flip_yaw
from tools.campaign import RunSpec, helix_description
from tools.progress import Progress, count_line
from tools.runner import Job, Runner, RunOutcome

# --- the paper's experiments (§5) ---------------------------------------------------------------
HELIX = Helix()  # eq. (44): A = 3 m, 1 m of climb per radian, starting at 3 m
HELIX_RADIUS_M = HELIX.radius
PATH_START = HELIX.point(HELIX.gamma_start)  # (3, 0, 3) paper frame
TANGENT_YAW_DEG = math.degrees(HELIX.heading(HELIX.gamma_start))  # 90°: along the path at its start
GEOMETRIC = ("nlgl", "carrot")  # followers that face the VTP (Algorithms 3-4)
CONTROL_ORIENTED = ("backstepping", "feedback-linearisation")  # Algorithms 1-2

CSV_FORMAT = "%.9g"
SERIES_COLUMNS = ("t_s", "x_m", "y_m", "z_m", "gamma_rad", "distance_m", "yaw_error_deg", "speed_mps",
                  "u_m1_pct", "u_m2_pct", "u_m3_pct", "u_m4_pct")
FAILURE_CHARS = 60  # of a failure's message in a progress line


def hover_spec(name: str, follower: str, position: tuple[float, float, float], yaw_deg: float,
               duration_s: float, params: dict | None = None, wind: dict | None = None) -> RunSpec:
    """A run from hover at ``position`` (paper frame) with yaw ``yaw_deg`` (paper frame)."""
    return RunSpec(name=name, follower=follower, position_ned=flip(*position), yaw_deg=flip_yaw(yaw_deg),
                   duration_s=duration_s, params=dict(params or {}), wind=wind, path=helix_description())


def failed_figure(failure) -> str:
    """A progress line's key figure for a run that failed."""
    return "FAILED " + str(failure)[:FAILURE_CHARS]


# --- per-run output ------------------------------------------------------------------------------
def write_series_csv(outcome: RunOutcome, path: Path) -> None:
    """The run's time series, paper frame, t from the run's start (plus the wind force if any)."""
    tr = outcome.track
    columns = [outcome.t, tr.position, tr.gamma, tr.distance, np.degrees(tr.yaw_error), tr.speed, tr.commands]
    names = list(SERIES_COLUMNS)
    if outcome.wind_force_ne is not None:
        columns.append(outcome.wind_force_ne)
        names += ["wind_north_n", "wind_east_n"]
    table = np.column_stack([np.asarray(c, dtype=float).reshape(len(tr), -1) for c in columns])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt=CSV_FORMAT)


def run_summary(outcome: RunOutcome, csv_path: Path | None, out_dir: Path) -> dict:
    job, record = outcome.job, outcome.record
    return {"name": job.name, "follower": job.follower, "condition": job.condition, "value": job.value,
            "group": job.group or None, "airframe": Path(job.airframe).stem, "params": job.spec.params,
            "position_ned": list(job.spec.position_ned), "yaw_ned_deg": job.spec.yaw_deg,
            "duration_s": job.spec.duration_s, "wind": job.spec.wind, "ok": outcome.ok, "failure": outcome.failure,
            "wall_s": round(outcome.wall_s, 2), "variants": record.variants if record else None,
            "compute_us": asdict(record.compute) if record else None,
            "csv": str(csv_path.relative_to(out_dir)) if csv_path else None,
            "run_dir": str(job.run_dir.relative_to(out_dir))}


def json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


# --- the campaign template ---------------------------------------------------------------------
@dataclass
class Context:
    out: Path
    followers: list[str]
    pool: Runner  # the Dask runner the runs go to
    results: dict = field(default_factory=dict)  # campaign name -> its results (this run or DIR's)
    d_ss: dict[str, float] | None = None  # given instead of the steady campaign's (tests, what-ifs)
    t_start: float = field(default_factory=time.perf_counter)

    def steady_distance(self) -> dict[str, float]:
        """d_ss of eq. (47): each follower's mean distance in the steady campaign's measured lap."""
        if self.d_ss is not None:
            return dict(self.d_ss)
        table = self.results.get("steady", {}).get("table6", {})
        return {f: v["ours"]["mean_distance_m"] for f, v in table.items()
                if v.get("ours", {}).get("mean_distance_m") is not None}


class Campaign:
    """One of the paper's campaigns: its runs (``jobs``), a progress line's key figure per run, and
    what its results add to the runs' summaries (``analyse``: tables, figures)."""

    name = ""
    title = ""
    needs_steady = False  # its analysis needs the steady campaign's d_ss

    def jobs(self, ctx: Context, out: Path) -> list[Job]:
        raise NotImplementedError

    def key_figure(self, ctx: Context, outcome: RunOutcome) -> str:
        if not outcome.ok:
            return failed_figure(outcome.failure)
        return f"mean d {np.mean(outcome.track.distance):.4f} m"

    def analyse(self, ctx: Context, out: Path, outcomes: list[RunOutcome], runs: list[dict]) -> dict:
        raise NotImplementedError

    # one campaign, start to end
    def run(self, ctx: Context) -> dict:
        out = ctx.out / self.name
        out.mkdir(parents=True, exist_ok=True)
        jobs = self.jobs(ctx, out)
        t0 = time.perf_counter()
        print(f"{self.name}: {len(jobs)} runs on {min(ctx.pool.workers, len(jobs))} worker(s)", file=sys.stderr,
              flush=True)

        bar = Progress()  # on a terminal: runs done and the time left under the runs' lines

        def finished(o: RunOutcome, done: int, total: int) -> None:
            elapsed = time.perf_counter() - ctx.t_start
            bar.note(f"  {self.name:<13} {done:>3}/{total:<3} {o.job.follower:<22} {o.job.condition:<24} "
                     f"{self.key_figure(ctx, o):<34} {o.wall_s:5.1f} s  [{elapsed // 60:.0f}:{elapsed % 60:04.1f}]")
            bar.update(count_line(self.name, done, total, time.perf_counter() - t0), force=True)

        with bar:
            bar.update(count_line(self.name, 0, len(jobs), 0.0))
            outcomes = ctx.pool.run(jobs, finished)
        runs = []
        for o in outcomes:
            csv = out / "series" / f"{o.job.name}.csv" if o.track is not None else None
            if csv:
                write_series_csv(o, csv)
            runs.append(run_summary(o, csv, ctx.out))
        results = {"campaign": self.name, "title": self.title, "followers": ctx.followers, "runs": runs,
                   "jobs": ctx.pool.workers}
        results.update(self.analyse(ctx, out, outcomes, runs))
        results["wall_time_s"] = time.perf_counter() - t0
        results["failed_runs"] = [r["name"] for r in runs if not r["ok"]]
        (out / "results.json").write_text(json.dumps(results, indent=2, default=json_default))
        return results
