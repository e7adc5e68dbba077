"""**realistic** (issue 11 §4): the followers on the paper's helix on a vehicle that senses like a real
one — the ``px4-sitl`` sensor profile (IMU, baro, magnetometer and GPS noise, GPS delay) and the
onboard EKF — calm and in Dryden turbulence over several seeds, beside the paper's idealised case
(ground truth for the estimate, no noise, no wind).

Every run is a ``quadpath fly`` from the ground (take-off, the laps, ending hovering: ``--finish
hover``): the EKF has to converge on the ground before the autopilot arms, as on a real vehicle, so a
run cannot start from a simulator reset in hover as the paper's campaigns do.  Runs are Dask tasks on ``--jobs`` workers
(``tools.runner``), each flight on a stack of its own; each is lockstep, so the numbers do not depend
on how many run side by side.

The metrics are ``quadpath fly``'s, of the last lap (the steady state, as Table 6), plus the
estimation error (estimate vs truth) where the EKF flies.  Layout of ``--out DIR``::

    DIR/realistic/results.json    every run, the per-condition table and rankings
    DIR/realistic/runs.csv        one row per run
    DIR/realistic/report.md       the tables beside the ideal case, the ranking changes and why
    DIR/realistic/*.png           mean distance per follower and condition; tracks vs the path
    DIR/realistic/runs/<run>/     each flight's run folder (truth log: --keep-truth)
"""

from __future__ import annotations

import logging
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from guidance.flight_plan import FINISH_HOVER
from tools.experiments.leaderboard import write_runs_csv
from tools.flight import FlightConfig, fly
from tools.formatting import distance
from tools.progress import Progress, count_line
from tools.runner import Runner

log = logging.getLogger(__name__)

NAME = "realistic"
SEEDS = (1, 2)  # sensor noise and turbulence histories; the same seeds for every follower
LAPS = 2.0  # the metrics describe the last lap (the first holds the take-off's transient)
#: W20 of the turbulent condition: at the helix's 3-10 m its mean wind (~2.6 m/s) pushes the hovering
#: vehicle with ~0.6 N through the airframe's drag law, the paper's wind's range (0-1 N, §5.4), with
#: light turbulence on top (σ_w = 0.1 W20)
DRYDEN_SPEED_MPS = 3.0
REALISTIC_SENSORS = "px4-sitl"
METRICS = ("mean_distance_m", "max_distance_m", "mean_abs_yaw_error_deg", "lap_time_s", "mean_speed_mps",
           "control_effort", "estimation_position_rms_m", "estimation_yaw_rms_deg")
CSV_COLUMNS = ("run", "follower", "condition", "seed", "completed", *METRICS, "wall_time_s", "realtime_factor",
               "failure")


@dataclass(frozen=True)
class Condition:
    """How the vehicle senses and what it flies in; ``overrides`` are FlightConfig fields."""

    name: str
    tag: str  # in run names
    overrides: dict = field(default_factory=dict)
    seeded: bool = True  # False: nothing random in it, one run per follower is the whole story

    def config(self, follower: str, seed: int, laps: float) -> FlightConfig:
        """From the ground (the EKF converges before arming, as on a vehicle) to a hover at the last
        lap's end: every metric is of the last lap, and the landing after it would be 20 simulated s
        of each run that measure nothing."""
        return replace(FlightConfig(follower=follower, path="helix", laps=laps, seed=seed, finish=FINISH_HOVER),
                       **self.overrides)


IDEAL = Condition("ideal", "ideal", {"sensors": "ideal", "estimator": "truth", "wind": "none"}, seeded=False)
CALM = Condition("px4-sitl + EKF, calm", "ekf-calm", {"sensors": REALISTIC_SENSORS, "estimator": "ekf", "wind": "none"})
TURBULENT = Condition(f"px4-sitl + EKF, Dryden {DRYDEN_SPEED_MPS:g} m/s", f"ekf-dryden{DRYDEN_SPEED_MPS:g}",
                      {"sensors": REALISTIC_SENSORS, "estimator": "ekf", "wind": f"dryden:{DRYDEN_SPEED_MPS:g}"})
CONDITIONS = (IDEAL, CALM, TURBULENT)


@dataclass(frozen=True)
class Run:
    name: str
    follower: str
    condition: Condition
    seed: int
    config: FlightConfig
    run_dir: Path


def plan(followers: list[str], seeds: tuple[int, ...], out: Path, conditions=CONDITIONS,
         laps: float = LAPS) -> list[Run]:
    runs = []
    for follower in followers:
        for c in conditions:
            for seed in (seeds if c.seeded else (0,)):
                tag = f"{follower.replace(':', '-')}-{c.tag}" + (f"-s{seed}" if c.seeded else "")
                runs.append(Run(tag, follower, c, seed, c.config(follower, seed, laps), out / "runs" / tag))
    return runs


def row_of(run: Run, metrics: dict) -> dict:
    return {"run": run.name, "follower": run.follower, "condition": run.condition.name,
            "seed": run.seed if run.condition.seeded else None, "completed": bool(metrics.get("completed")),
            **{k: _finite(metrics.get(k)) for k in METRICS}, "laps_measured": len(metrics.get("laps") or []),
            "laps_requested": run.config.laps, "sim_time_s": metrics.get("sim_time_s"),
            "wall_time_s": metrics.get("wall_time_s"),
            "realtime_factor": metrics.get("realtime_factor"), "failure": metrics.get("failure")}


def _finite(value):
    return float(value) if isinstance(value, (int, float)) and math.isfinite(value) else None


def aggregate(rows: list[dict], followers: list[str], conditions: list[str]) -> dict:
    """Per condition and follower: mean, min and max over the seeds of each metric (completed runs),
    and how many runs completed."""
    table: dict[str, dict[str, dict]] = {}
    for c in conditions:
        table[c] = {}
        for f in followers:
            mine = [r for r in rows if r["follower"] == f and r["condition"] == c]
            done = [r for r in mine if r["completed"]]
            entry = {"runs": len(mine), "completed": len(done)}
            for k in METRICS:
                vals = [r[k] for r in done if r[k] is not None]
                entry[k] = float(np.mean(vals)) if vals else None
                entry[k + "_range"] = [float(min(vals)), float(max(vals))] if vals else None
            table[c][f] = entry
    return table


def ranking(table: dict, condition: str) -> list[str]:
    """Followers best first in one condition: all runs completed, then the least mean distance."""
    entries = table[condition]

    def key(f):
        e = entries[f]
        d = e["mean_distance_m"]
        return (e["completed"] < e["runs"], math.inf if d is None else d)

    return sorted(entries, key=key)


def rank_changes(table: dict, baseline: str) -> list[dict]:
    """Where each follower places in each condition against the baseline, and the distance ratio."""
    base = ranking(table, baseline)
    out = []
    for c in table:
        if c == baseline:
            continue
        order = ranking(table, c)
        for f in base:
            b, e = table[baseline][f]["mean_distance_m"], table[c][f]["mean_distance_m"]
            out.append({"condition": c, "follower": f, "place_baseline": base.index(f) + 1,
                        "place": order.index(f) + 1,
                        "distance_ratio": (e / b) if (b and e is not None) else None})
    return out


def flights(runs: list[Run], flight, jobs: int, out: Path, scheduler: str | None, in_process: bool):
    """(run, metrics, exception or None) as each flight ends: on the Dask runner's workers (each flight
    starts its own stack there), or in threads of this process (``in_process``: a test's stand-in)."""
    if in_process:
        with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
            futures = {pool.submit(flight, r.config, r.run_dir): r for r in runs}
            for future in as_completed(futures):
                exc = future.exception()
                yield futures[future], None if exc else future.result(), exc
        return
    with Runner(out / "stacks", jobs, scheduler=scheduler) as runner:
        for i, metrics, exc in runner.calls(flight, [(r.config, r.run_dir) for r in runs]):
            yield runs[i], metrics, exc


def run_realistic(out: Path, followers: list[str], seeds: tuple[int, ...] = SEEDS, jobs: int = 2,
                  conditions=CONDITIONS, laps: float = LAPS, flight=fly, scheduler: str | None = None,
                  in_process: bool = False) -> dict:
    """Fly every run into ``out/realistic``; write its results, runs.csv, figures and report.
    ``flight(config, run_dir) -> metrics`` is ``tools.flight.fly``, on ``jobs`` Dask workers (or the
    cluster at ``scheduler``); a test may give another, and fly it ``in_process``."""
    out = Path(out) / NAME
    out.mkdir(parents=True, exist_ok=True)
    runs = plan(list(followers), tuple(seeds), out, conditions, laps)
    t0 = time.perf_counter()
    print(f"{NAME}: {len(runs)} flights on {jobs} stack(s): {len(followers)} followers × "
          f"{', '.join(c.name for c in conditions)} (seeds {', '.join(map(str, seeds))})", file=sys.stderr, flush=True)
    rows: dict[str, dict] = {}
    bar = Progress()  # on a terminal: flights done and the time left under the flights' lines
    with bar:
        for done, (run, metrics, exc) in enumerate(flights(runs, flight, jobs, out, scheduler, in_process), 1):
            if exc is not None:  # one broken flight is a failed row, not a lost campaign
                log.error("run %s: %s", run.name, exc)
                metrics = {"completed": False, "failure": f"{type(exc).__name__}: {exc}"}
            rows[run.name] = row = row_of(run, metrics)
            elapsed = time.perf_counter() - t0
            figure = f"d {distance(row['mean_distance_m'])}" if row["completed"] else \
                "NOT COMPLETED " + str(row["failure"] or "")[:45]
            bar.note(f"  {NAME} {done:>3}/{len(runs):<3} {run.follower:<22} {run.condition.name:<30} "
                     f"{'' if not run.condition.seeded else f'seed {run.seed}':<7} {figure:<30} "
                     f"[{elapsed // 60:.0f}:{elapsed % 60:04.1f}]")
            bar.update(count_line(NAME, done, len(runs), elapsed, "flights"), force=True)
    ordered = [rows[r.name] for r in runs]
    names = [c.name for c in conditions]
    table = aggregate(ordered, list(followers), names)
    results = {"campaign": NAME, "followers": list(followers), "seeds": list(seeds), "laps": laps,
               "conditions": [{"name": c.name, "overrides": c.overrides, "seeded": c.seeded} for c in conditions],
               "rows": ordered, "table": table,
               "rankings": {c: ranking(table, c) for c in names},
               "rank_changes": rank_changes(table, names[0]),
               "wall_time_s": time.perf_counter() - t0, "jobs": jobs,
               "failed_runs": [r["run"] for r in ordered if not r["completed"]]}
    write_runs_csv(out / "runs.csv", ordered, CSV_COLUMNS)
    from tools.plots import realistic as figures  # matplotlib only when the campaign draws
    from tools.report.realistic import write_realistic_report

    results["figures"] = [p.name for p in (figures.distance_chart(out / "realistic_distance.png", results),
                                            figures.tracks(out / "realistic_tracks.png", results, runs)) if p]
    import json

    from tools.experiments.base import json_default

    (out / "results.json").write_text(json.dumps(results, indent=2, default=json_default))
    write_realistic_report(out / "report.md", results)
    return results
