"""``quadpath bench --vehicles 1 2 4``: what each more vehicle in the world costs, side by side.

In interleaved rounds, the same lockstep flight (NLGL on the helix, a fraction of a lap) with N
vehicles in one world, for each N asked: the chain's real-time factor (the simulator's simulated
time over its wall time, from the first answer to the end, as ``quadpath bench``), the vehicle-
seconds simulated per wall second (N × that factor: the world's throughput), and the wall time per
simulated second relative to one vehicle's (the cost's growth: N would be a world that costs each
vehicle what one alone costs).  A vehicle is three processes (its autopilot and guidance, and its
share of the simulator), so once N × 3 processes outnumber the cores, the cost grows at least as N.

The wall clock of a shared machine also measures everyone else's work, so each flight's **CPU time**
is counted too: every process of the stack is this process's child, and once waited for its user and
system time is in ``getrusage(RUSAGE_CHILDREN)``; CPU s per simulated s (and per vehicle) is what the
world costs whatever else runs beside it.
"""

from __future__ import annotations

import json
import os
import resource
from pathlib import Path

from tools.bench import _median
from tools.flight import FlightConfig, fly


def run_fleet_bench(args) -> int:
    out_dir = Path(args.out) / "vehicles"
    counts = sorted(set(args.vehicles))
    laps = args.fleet_laps
    rounds: list[dict] = []
    failed = []
    for r in range(args.rounds):
        row = {}
        for n in counts:
            run_dir = out_dir / f"round{r}" / f"n{n}"
            cpu_before = children_cpu_s()
            m = fly(FlightConfig(follower="nlgl", laps=laps, vehicles=n, gcs_streams=True), run_dir)
            cpu = children_cpu_s() - cpu_before
            if not m.get("completed"):
                failed.append(n)
            sim_s = m.get("sim_time_s") or 0.0
            row[n] = {"rtf": m.get("realtime_factor"), "sim_time_s": sim_s, "wall_time_s": m.get("wall_time_s"),
                      "cpu_s": cpu, "cpu_s_per_sim_s": cpu / sim_s if sim_s else None}
            print(f"round {r + 1}/{args.rounds}  {n} vehicle(s)  {m.get('realtime_factor') or 0:5.2f}× real time"
                  f"  ({sim_s:.1f} s simulated, {m.get('wall_time_s') or 0:.1f} s wall, {cpu:.1f} CPU s)", flush=True)
        rounds.append(row)
    table = summarise(rounds, counts)
    results = {"laps": laps, "follower": "nlgl", "path": "helix", "cpus": os.cpu_count(),
               "load_average": os.getloadavg(), "rounds": rounds, "table": table}
    print_table(table)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
    return 1 if failed else 0


def children_cpu_s() -> float:
    """User + system CPU s of every child process waited for so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def summarise(rounds: list[dict], counts: list[int]) -> dict:
    """Per N: the median real-time factor over the rounds, N × it, and the cost per simulated second
    relative to the smallest N's (per vehicle: that divided by N over the smallest N)."""
    out = {}
    for n in counts:
        rtf = _median([row[n]["rtf"] for row in rounds if row[n]["rtf"]])
        cpu = _median([row[n]["cpu_s_per_sim_s"] for row in rounds if row[n]["cpu_s_per_sim_s"]])
        out[n] = {"rtf": rtf, "vehicle_seconds_per_wall_s": n * rtf if rtf else None,
                  "cpu_s_per_sim_s": cpu, "cpu_s_per_vehicle_sim_s": cpu / n if cpu else None}
    base_n = counts[0]
    base = out[base_n]["rtf"]
    for n in counts:
        rtf = out[n]["rtf"]
        out[n]["cost_vs_first"] = base / rtf if base and rtf else None
        out[n]["cost_per_vehicle_vs_first"] = (base / rtf) * base_n / n if base and rtf else None
    return out


def print_table(table: dict) -> None:
    print()
    print(f"{'vehicles':>8} {'chain ×':>8} {'vehicle-s / wall s':>19} {'wall per sim s':>15} {'per vehicle':>12} "
          f"{'CPU s / sim s':>14} {'per vehicle':>12}")
    for n, v in table.items():
        cells = [f"{v[k]:.2f}" if v[k] is not None else "-" for k in
                 ("rtf", "vehicle_seconds_per_wall_s", "cost_vs_first", "cost_per_vehicle_vs_first",
                  "cpu_s_per_sim_s", "cpu_s_per_vehicle_sim_s")]
        print(f"{n:>8} {cells[0]:>8} {cells[1]:>19} {cells[2] + '×':>15} {cells[3] + '×':>12} {cells[4]:>14} "
              f"{cells[5]:>12}")
