"""What recording and watching cost a flight: the chain's real-time factor (the simulator's own
figure, ``realtime_factor``) of the same lockstep flight plain, with ``--record`` and with a viewer
connected to ``--watch``, in interleaved rounds (the machine is shared and noisy: compare within a
round, report the median ratio).  Also the truth log's bytes (identical in every flight), the file's
size and the wall time of writing it after the landing.

    python -m tools.recording.cost [--rounds 5] [--laps 0.25] [--out runs/recording-cost] [--json FILE]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import socket
import statistics
import sys
import time
from pathlib import Path

from tools.flight import FlightConfig, fly
from tools.launch import free_port
from tools.recording.viewer_client import ViewerClient

MODES = ("plain", "record", "watched")


def one_flight(mode: str, cfg: FlightConfig, run_dir: Path) -> dict:
    kw: dict = {}
    viewers: list[ViewerClient] = []
    if mode == "record":
        kw["mcap"] = run_dir / "flight.mcap"
    elif mode == "watched":
        kw["watch_port"] = port = free_port(socket.SOCK_STREAM)
        kw["monitor"] = lambda stack: viewers.append(ViewerClient.watching(port, wall_s=3600)) or viewers[-1]
    t0 = time.perf_counter()
    m = fly(cfg, run_dir, **kw)
    total = time.perf_counter() - t0
    return {"mode": mode, "realtime_factor": m["realtime_factor"], "sim_time_s": m["sim_time_s"],
            "flight_wall_s": m["wall_time_s"], "command_wall_s": total,
            "truth_sha256": hashlib.sha256((run_dir / "truth.bin").read_bytes()).hexdigest(),
            "mcap_bytes": (run_dir / "flight.mcap").stat().st_size if mode == "record" else None,
            "viewer_messages": sum(viewers[0].received.values()) if viewers else None}


def measure(rounds: int, laps: float, out: Path) -> dict:
    cfg = FlightConfig(follower="nlgl", laps=laps)
    flights = []
    for r in range(rounds):
        for mode in MODES:
            row = {"round": r, **one_flight(mode, cfg, out / f"{mode}-{r}")}
            flights.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    by_round = {r: {f["mode"]: f for f in flights if f["round"] == r} for r in range(rounds)}
    ratios = {mode: [by_round[r][mode]["realtime_factor"] / by_round[r]["plain"]["realtime_factor"]
                     for r in range(rounds)] for mode in MODES[1:]}
    records = [f for f in flights if f["mode"] == "record"]
    sim_s = statistics.median(f["sim_time_s"] for f in records)
    write_s = [f["command_wall_s"] - f["flight_wall_s"] for f in records]
    return {"rounds": rounds, "laps": laps, "flights": flights,
            "rtf_ratio": {m: {"median": statistics.median(v), "min": min(v), "max": max(v)} for m, v in ratios.items()},
            "truth_identical": len({f["truth_sha256"] for f in flights}) == 1,
            "mcap_mb_per_sim_minute": statistics.median(f["mcap_bytes"] for f in records) / sim_s * 60 / 1e6,
            "write_wall_s_per_sim_s": statistics.median(write_s) / sim_s}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.recording.cost", description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--laps", type=float, default=0.25)
    ap.add_argument("--out", type=Path, default=Path("runs/recording-cost"))
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    result = measure(args.rounds, args.laps, args.out)
    summary = {k: v for k, v in result.items() if k != "flights"}
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
