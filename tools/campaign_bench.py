"""``quadpath bench --campaign FILE``: a campaign's throughput, flights per hour, for 1 and 2 (or
``--workers``) local Dask workers side by side in one invocation.

Each worker count flies every run of the file from scratch (a fresh results folder, so nothing is
reused) on a fresh ``LocalCluster``.  Two figures per count: over the whole wall time (cluster and
stack start included: what a user waits for) and in steady state (from the first run finished to the
last, stacks warm: what a long campaign gets).  Every run is lockstep, so the counts fly the same
numbers; the bench checks that the truth logs' digests agree.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from tools.runner import Job, Runner
from tools.sweep import load_sweep
from tools.sweep_run import measure


def fly_all(sweep, workers: int, root: Path, log_level: str) -> dict:
    runs = [r for r in sweep.runs() if r.spec is not None]
    jobs = [Job(sweep.name, r.follower, r.condition, sweep.laps, r.spec, root / "runs" / r.name, r.airframe,
                r.path, r.sensors, keep_truth=False) for r in runs]
    t0 = time.perf_counter()
    finished, digests = [], {}
    with Runner(root / "stacks", workers, log_level) as runner:
        for i, row in runner.stream(jobs, reduce=measure):
            finished.append(time.perf_counter() - t0)
            digests[runs[i].key] = row.get("truth_sha256")
            print(f"  {workers} worker(s): {len(finished)}/{len(jobs)} {runs[i].name} {row['status']} "
                  f"{row['wall_s']:.1f} s", file=sys.stderr, flush=True)
    wall = time.perf_counter() - t0
    steady = finished[-1] - finished[0] if len(finished) > 1 else None
    sim_s = sum(r.spec.duration_s for r in runs)
    return {"workers": workers, "runs": len(jobs), "simulated_s": sim_s, "wall_s": wall,
            "flights_per_hour": len(jobs) / wall * 3600.0,
            "steady_flights_per_hour": (len(jobs) - 1) / steady * 3600.0 if steady else None,
            "first_run_s": finished[0] if finished else None, "digests": digests}


def run_campaign_bench(args) -> int:
    sweep = load_sweep(args.campaign)
    rows = []
    with tempfile.TemporaryDirectory(prefix="quadpath-campaign-bench-") as tmp:
        for n in args.workers:
            rows.append(fly_all(sweep, n, Path(tmp) / f"w{n}", getattr(args, "log_level", "WARNING")))
    same = all(r["digests"] == rows[0]["digests"] for r in rows)
    base = rows[0]["flights_per_hour"]
    print(f"campaign {sweep.name} ({args.campaign}): {rows[0]['runs']} runs, "
          f"{rows[0]['simulated_s']:.0f} simulated s in all; truth logs identical across worker counts: {same}")
    print(f"{'workers':>7} {'wall s':>8} {'flights/h':>10} {'×':>5} {'steady flights/h':>17} {'first run s':>12}")
    for r in rows:
        steady = f"{r['steady_flights_per_hour']:17.0f}" if r["steady_flights_per_hour"] else f"{'-':>17}"
        print(f"{r['workers']:>7} {r['wall_s']:8.1f} {r['flights_per_hour']:10.0f} "
              f"{r['flights_per_hour'] / base:5.2f} {steady} {r['first_run_s']:12.1f}")
    if args.json:
        args.json.write_text(json.dumps({"campaign": str(args.campaign), "rows": rows, "identical": same}, indent=2))
    return 0 if same else 1
