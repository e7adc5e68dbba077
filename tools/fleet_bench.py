"""``quadpath bench --vehicles 1 2 4``: what each more vehicle in the world costs, side by side.

In interleaved rounds, the same lockstep flight (NLGL on the helix, a fraction of a lap) with N
vehicles in one world, for each N asked: the chain's real-time factor (the simulator's simulated
time over its wall time, from the first answer to the end, as ``quadpath bench``), the vehicle-
seconds simulated per wall second (N × that factor: the world's throughput), and the wall time per
simulated second relative to one vehicle's (the cost's growth: N would be a world that costs each
vehicle what one alone costs).  A vehicle is three processes (its autopilot and guidance, and its
share of the simulator), so once N × 3 processes outnumber the cores, the cost grows at least as N.
"""

from __future__ import annotations

import json
import os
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
            m = fly(FlightConfig(follower="nlgl", laps=laps, vehicles=n, gcs_streams=True), run_dir)
            if not m.get("completed"):
                failed.append(n)
            row[n] = {"rtf": m.get("realtime_factor"), "sim_time_s": m.get("sim_time_s"),
                      "wall_time_s": m.get("wall_time_s")}
            print(f"round {r + 1}/{args.rounds}  {n} vehicle(s)  {m.get('realtime_factor') or 0:5.2f}× real time"
                  f"  ({m.get('sim_time_s') or 0:.1f} s simulated, {m.get('wall_time_s') or 0:.1f} s wall)", flush=True)
        rounds.append(row)
    table = summarise(rounds, counts)
    results = {"laps": laps, "follower": "nlgl", "path": "helix", "cpus": os.cpu_count(),
               "load_average": os.getloadavg(), "rounds": rounds, "table": table}
    print_table(table)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
    return 1 if failed else 0


def summarise(rounds: list[dict], counts: list[int]) -> dict:
    """Per N: the median real-time factor over the rounds, N × it, and the cost per simulated second
    relative to the smallest N's (per vehicle: that divided by N over the smallest N)."""
    out = {}
    for n in counts:
        rtf = _median([row[n]["rtf"] for row in rounds if row[n]["rtf"]])
        out[n] = {"rtf": rtf, "vehicle_seconds_per_wall_s": n * rtf if rtf else None}
    base_n = counts[0]
    base = out[base_n]["rtf"]
    for n in counts:
        rtf = out[n]["rtf"]
        out[n]["cost_vs_first"] = base / rtf if base and rtf else None
        out[n]["cost_per_vehicle_vs_first"] = (base / rtf) * base_n / n if base and rtf else None
    return out


def print_table(table: dict) -> None:
    print()
    print(f"{'vehicles':>8} {'chain ×':>8} {'vehicle-s / wall s':>19} {'wall per sim s':>15} {'per vehicle':>12}")
    for n, v in table.items():
        cells = [f"{v[k]:.2f}" if v[k] is not None else "-" for k in
                 ("rtf", "vehicle_seconds_per_wall_s", "cost_vs_first", "cost_per_vehicle_vs_first")]
        print(f"{n:>8} {cells[0]:>8} {cells[1]:>19} {cells[2] + '×':>15} {cells[3] + '×':>12}")
