"""Flying a campaign file's sweep (``tools.sweep``) on the Dask runner, resumable.

Each finished run's row is appended to ``OUT/runs.jsonl`` at once (one JSON line, flushed), keyed by
the run's configuration hash; a later invocation with the same or a grown file flies only the runs
whose key has no row yet, so an interrupted campaign resumes where it stopped.  A run whose task was
lost (status ``error``: every worker that took it died, the stack broke) gets no row and is flown
again next time; a run that flew and failed (the follower diverged) keeps its row: lockstep, it
would fail the same way.  Layout of ``OUT``::

    OUT/runs.jsonl      the store: one row per run ever finished here
    OUT/results.csv     this file's runs, one row each (refusals too), in the file's order
    OUT/results.json    the same rows with the campaign's description and counts
    OUT/report.md       the summary: mean distance per follower and condition, the parameter grids
    OUT/*.png           its figures
    OUT/runs/<run>/     each run's flight record and spec (truth log: --keep-truth)
"""

from __future__ import annotations

import csv
import json
import logging
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np

from tools.progress import Progress, count_line
from tools.runner import Job, Runner, RunOutcome
from tools.sweep import Sweep, SweepRun

log = logging.getLogger(__name__)

STORE = "runs.jsonl"
METRICS = ("mean_distance_m", "max_distance_m", "mean_abs_yaw_error_deg", "mean_speed_mps", "control_effort",
           "gamma_travelled", "lap_time_s")
CSV_COLUMNS = ("key", "name", "follower", "path", "wind", "seed", "airframe", "sensors", "params", "path_params",
               "start_offset_m", "status", "course_completed", "laps_completed", *METRICS, "compute_us_mean",
               "truth_sha256", "wall_s", "worker", "failure")


def measure(outcome: RunOutcome) -> dict:
    """(on the worker) a run's row: status and the metrics over the whole run from the follower's
    take-over; ``lap_time_s`` is the first lap's, ``course_completed`` whether every lap of the course
    was flown before the run's time ended.  Status: ``ok`` (flown to its end), ``failed`` (the
    follower or the flight failed), ``error`` (the run was not flown: no row is kept)."""
    row = {"failure": outcome.failure, "wall_s": round(outcome.wall_s, 3), "worker": outcome.worker,
           "truth_sha256": outcome.truth_digest,
           "compute_us_mean": outcome.record.compute.mean_us if outcome.record else None}
    track = outcome.track
    if outcome.record is None:
        return {**row, "status": "error", "laps_completed": 0, "course_completed": False}
    if track is None or len(track) < 2:
        return {**row, "status": "failed", "laps_completed": 0, "course_completed": False}
    laps_asked = outcome.job.value or 1.0  # a sweep's Job carries its laps as the swept value
    laps = track.laps(track.path.lap_gamma, laps_asked)  # a fractional last lap counts as one
    whole = track.segment(0, len(track))
    complete = len(laps) >= math.ceil(laps_asked - 1e-9)
    row.update({k: whole.get(k) for k in METRICS if k != "lap_time_s"})
    row["lap_time_s"] = laps[0]["lap_time_s"] if laps else None
    row["laps_completed"] = len(laps)
    row["course_completed"] = complete
    row["status"] = "ok" if outcome.ok else "failed"
    return row


class Store:
    """``runs.jsonl``: rows by key, appended one line per finished run (the last line of a key wins)."""

    def __init__(self, path: Path):
        self.path = path
        self.rows: dict[str, dict] = {}
        if path.exists():
            for n, line in enumerate(path.read_text().splitlines(), 1):
                try:
                    row = json.loads(line)
                    self.rows[row["key"]] = row
                except (ValueError, KeyError, TypeError):  # a line cut by a kill: that run is flown again
                    log.warning("%s:%d: not a row, ignored", path, n)

    def add(self, row: dict) -> None:
        self.rows[row["key"]] = row
        with open(self.path, "a") as fh:
            fh.write(json.dumps(row, allow_nan=False, default=_plain) + "\n")
            fh.flush()


def run_sweep(sweep: Sweep, out: Path, jobs: int = 2, scheduler: str | None = None, log_level: str = "WARNING",
              keep_truth: bool = False) -> dict:
    """Fly the runs of ``sweep`` that ``out`` has no row for; write the results, report and figures.
    Returns the summary (``flown``: how many runs this invocation flew)."""
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    runs = sweep.runs()
    store = Store(out / STORE)
    todo = [r for r in runs if r.spec is not None and r.key not in store.rows]
    reused = sum(1 for r in runs if r.spec is not None and r.key in store.rows)
    refused = sum(1 for r in runs if r.spec is None)
    print(f"campaign {sweep.name}: {len(runs)} runs ({reused} done before, {refused} refused), "
          f"{len(todo)} to fly", file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    lost: dict[str, dict] = {}
    workers = 0
    if todo:
        jobs_ = [Job(sweep.name, r.follower, r.condition, sweep.laps, r.spec, out / "runs" / r.name, r.airframe,
                     r.path, r.sensors, keep_truth) for r in todo]
        bar = Progress()
        with bar, Runner(out / "stacks", jobs, log_level, scheduler=scheduler) as runner:
            workers = runner.workers
            bar.update(count_line(sweep.name, 0, len(todo), 0.0))
            for done, (i, measured) in enumerate(runner.stream(jobs_, reduce=measure), 1):
                run = todo[i]
                row = {**run.columns(), **measured}
                if measured["status"] == "error":
                    lost[run.key] = row
                else:
                    store.add(row)
                elapsed = time.perf_counter() - t0
                figure = (f"d {row['mean_distance_m']:.4f} m" if row.get("mean_distance_m") is not None
                          else str(row["failure"] or "")[:50])
                bar.note(f"  {done:>4}/{len(todo):<4} {run.follower:<22} {run.condition:<28} seed {run.seed:<3} "
                         f"{row['status']:<10} {figure:<30} {row['wall_s']:6.1f} s")
                bar.update(count_line(sweep.name, done, len(todo), elapsed), force=True)
    wall = time.perf_counter() - t0
    rows = []
    for r in runs:
        if r.spec is None:
            rows.append({**r.columns(), "status": "refused", "failure": r.refusal})
        else:
            rows.append(store.rows.get(r.key) or lost.get(r.key) or {**r.columns(), "status": "error"})
    summary = {"campaign": sweep.name, "file": str(sweep.source), "runs": len(runs), "flown": len(todo),
               "reused": reused, "refused": refused, "lost": len(lost), "workers": workers,
               "wall_time_s": wall, "flights_per_hour": len(todo) / wall * 3600.0 if todo and wall > 0 else None,
               "followers": sweep.followers, "rows": rows}
    write_csv(out / "results.csv", rows)
    (out / "results.json").write_text(json.dumps(summary, indent=2, allow_nan=False, default=_plain))
    from tools.plots.sweep import distance_by_condition  # matplotlib only when a campaign draws
    from tools.report.sweep import write_sweep_report

    summary["figures"] = [p.name for p in [distance_by_condition(out / "mean_distance.png", summary)] if p]
    write_sweep_report(out / "report.md", summary)
    return summary


def write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: _cell(r.get(k)) for k in CSV_COLUMNS})


def _cell(value):
    if value is None:
        return ""
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    return repr(value) if isinstance(value, float) else value  # repr: every bit of a float, as in the JSON


def _plain(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, (tuple, Path)):
        return list(value) if isinstance(value, tuple) else str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


__all__ = ["SweepRun", "run_sweep", "measure"]


def command(args) -> int:
    """``quadpath campaign FILE.toml [--out DIR] [--jobs N | --scheduler tcp://HOST:PORT] [--keep-truth]
    [--list]``: one line per problem and exit 2 for a bad file; 1 if a run was lost or failed."""
    from tools.sweep import SweepError, load_sweep

    try:
        sweep = load_sweep(args.file)
        runs = sweep.runs()
    except SweepError as exc:
        print(f"quadpath campaign: error: {exc}", file=sys.stderr)
        return 2
    if args.list:
        for r in runs:
            print(f"{r.key[:16]}  {r.name}" + (f"  (refused: {r.refusal})" if r.refusal else ""))
        print(f"{len(runs)} runs")
        return 0
    out = args.out or Path("runs") / f"campaign-{sweep.name}"
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # as Ctrl-C: the workers stop their stacks in order
    summary = run_sweep(sweep, out, args.jobs, args.scheduler, getattr(args, "log_level", "WARNING"),
                        args.keep_truth)
    bad = [r["name"] for r in summary["rows"] if r["status"] in ("failed", "error")]
    print(f"quadpath campaign {sweep.name}: {summary['runs']} runs, {summary['flown']} flown now "
          f"({summary['reused']} done before, {summary['refused']} refused) in {summary['wall_time_s']:.0f} s "
          f"on {summary['workers']} worker(s); report: {Path(out) / 'report.md'}"
          + (f"; FAILED or lost: {', '.join(bad)}" if bad else ""))
    return 1 if bad else 0
