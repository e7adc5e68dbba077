"""``quadpath bench --soak``: a long lockstep flight (laps of a circle), watched for what only time shows.

* **memory**: every process's resident set (VmRSS, and the kernel's peak VmHWM) from
  ``/proc/PID/status``, sampled about once a wall second with the simulated time and the guidance's
  phase it was taken at; reported at the start, after the warm-up, at the end of the laps, and the
  growth in between — over the laps only: take-off and landing are transitions, and a process that
  writes its summary at exit allocates for it (about 1 MB each);
* **lockstep misses**: answers the autopilot gave up waiting for (its summary's ``lockstep``) and
  HIL steps the simulator had to resend once running (``sensor_resends_running``) — both zero when
  the chain never stalled;
* **the truth log complete**: a row for every HIL step the simulator took, time strictly increasing
  by exactly one HIL period from 0, nothing missing.

A circle, not the paper's helix: a helix climbs 2π m a lap, so an hour of it ends 560 m up, and
the landing from there would take as long again.  The suite flies five simulated minutes of it
(tests/test_soak.py); the default here is one hour.
"""

from __future__ import annotations

import contextlib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadpath_interfaces.bus import guidance_status_key, open_session
from quadpath_interfaces.truth import TruthLog
from tools.flight import FlightConfig, fly
from tools.launch import Stack

SOAK_FOLLOWER = "nlgl"
SOAK_PATH = "circle"  # radius 3 m, 3 m up: 18.85 m a lap
LAP_S = 37.7  # simulated s per lap at NLGL's 0.5 m/s
TAKEOFF_AND_LANDING_S = 35.0  # simulated s around the laps: take-off, settling at the path start, landing
WARMUP_SIM_S = 60.0  # simulated s before the memory baseline: imports, first allocations, buffers filled
SAMPLE_EVERY_S = 1.0  # wall s between memory samples
FOLLOW = "follow"  # the guidance's phase while it flies the laps
KB = 1024


def soak_config(sim_minutes: float) -> FlightConfig:
    """About ``sim_minutes`` of simulated flight in whole and part laps; GCS streams at heartbeat only:
    nobody listens, and they would only slow the chain."""
    laps = max(0.1, (sim_minutes * 60.0 - TAKEOFF_AND_LANDING_S) / LAP_S)
    return FlightConfig(follower=SOAK_FOLLOWER, path=SOAK_PATH, laps=round(laps, 2), gcs_streams=False)


def read_memory_kb(pid: int) -> tuple[int, int] | None:
    """(VmRSS, VmHWM) of a live process in kB, from /proc (None once it has gone)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
    try:
        return int(fields["VmRSS"].split()[0]), int(fields["VmHWM"].split()[0])
    except (KeyError, ValueError, IndexError):
        return None


@dataclass
class MemoryWatch:
    """Samples the stack's processes about every SAMPLE_EVERY_S; the simulated time of a sample is the
    latest the guidance published (``quadpath/<vehicle>/guidance/status``), with its phase."""

    stack: Stack
    samples: list[dict] = field(default_factory=list)  # {"wall_s", "sim_s", "phase", "<process>": [rss, hwm kB]}
    _sim_s: float = 0.0
    _phase: str = ""
    _next: float = 0.0

    def __post_init__(self) -> None:
        self._t0 = time.perf_counter()
        self._session = open_session(connect=[self.stack.ports.zenoh_endpoint])
        self._sub = self._session.declare_subscriber(guidance_status_key(self.stack.vehicle), self._on_status)

    def _on_status(self, sample) -> None:
        try:
            status = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        t = status.get("t")
        if isinstance(t, (int, float)):
            self._sim_s = max(self._sim_s, float(t))
        self._phase = str(status.get("phase", ""))

    def poll(self) -> None:
        now = time.perf_counter()
        if now < self._next:
            return
        self._next = now + SAMPLE_EVERY_S
        row: dict = {"wall_s": now - self._t0, "sim_s": self._sim_s, "phase": self._phase}
        for name, process in self.stack.processes.items():
            mem = read_memory_kb(process.pid) if process.running() else None
            if mem is not None:
                row[name] = list(mem)
        self.samples.append(row)

    def close(self) -> None:
        with contextlib.suppress(Exception):  # a zenoh session closing late must not fail the soak
            self._sub.undeclare()
            self._session.close()


def memory_report(samples: list[dict], warmup_sim_s: float = WARMUP_SIM_S) -> dict:
    """Per process, MB: the first sample, the first of the laps after the warm-up, the last of the
    laps, the peak (VmHWM), and the growth from the warm-up to the end of the laps (MB, per cent)."""
    names = sorted({k for row in samples for k in row} - {"wall_s", "sim_s", "phase"})
    out = {}
    for name in names:
        rows = [r for r in samples if name in r]
        if not rows:
            continue
        laps = [r for r in rows if r["phase"] == FOLLOW] or rows
        warm = next((r for r in laps if r["sim_s"] >= warmup_sim_s), laps[-1])
        start, base, end = rows[0][name][0] / KB, warm[name][0] / KB, laps[-1][name][0] / KB
        out[name] = {"start_mb": start, "warm_mb": base, "warm_sim_s": warm["sim_s"], "end_mb": end,
                     "end_sim_s": laps[-1]["sim_s"],
                     "peak_mb": max(r[name][1] for r in rows) / KB, "growth_mb": end - base,
                     "growth_percent": 100.0 * (end - base) / base if base else math.nan, "samples": len(rows)}
    return out


def truth_completeness(truth_path: Path, hil_steps: int) -> dict:
    """Every HIL step in the log once, at t = k × the header's HIL period from 0: no gap, no repeat,
    nothing out of order."""
    truth = TruthLog.read(truth_path)
    hil_period_s = truth.header["hil_period_us"] * 1e-6
    t = truth["t"]
    steps = np.diff(t)
    gaps = int(np.count_nonzero(steps > 1.5 * hil_period_s))
    backwards = int(np.count_nonzero(steps <= 0.0))
    off_grid = int(np.count_nonzero(np.abs(steps - hil_period_s) > 1e-6))
    first, last = (float(t[0]), float(t[-1])) if len(t) else (math.nan, math.nan)
    return {"rows": len(t), "hil_steps": hil_steps, "first_t_s": first, "last_t_s": last,
            "gaps": gaps, "not_increasing": backwards, "off_period": off_grid,
            "complete": len(t) == hil_steps and len(t) > 0 and first == 0.0 and off_grid == 0}


def soak_flight(sim_minutes: float, out_dir: Path) -> dict:
    """Fly the soak and judge it: the flight's metrics, memory, lockstep misses, the truth log."""
    cfg = soak_config(sim_minutes)
    watches: list[MemoryWatch] = []

    def watch(stack: Stack) -> MemoryWatch:
        watches.append(MemoryWatch(stack))
        return watches[-1]

    run_dir = Path(out_dir)
    metrics = fly(cfg, run_dir, monitor=watch)
    sitl = json.loads((run_dir / "sitl.json").read_text())
    autopilot = json.loads((run_dir / "autopilot.json").read_text())
    lockstep = autopilot.get("lockstep") or {}
    samples = watches[0].samples if watches else []
    return {
        "follower": cfg.follower, "path": cfg.path, "laps": cfg.laps, "sim_minutes_asked": sim_minutes,
        "completed": bool(metrics.get("completed")), "failure": metrics.get("failure"),
        "sim_time_s": metrics.get("sim_time_s"), "wall_time_s": metrics.get("wall_time_s"),
        "realtime_factor": metrics.get("realtime_factor"),
        "memory": memory_report(samples),
        "lockstep": {"answered": lockstep.get("answered"), "misses": lockstep.get("misses"),
                     "sensor_resends_running": sitl.get("sensor_resends_running")},
        "truth": truth_completeness(run_dir / "truth.bin", sitl["hil_steps"]),
        "run_dir": str(run_dir), "memory_samples": samples,
    }


def soak_verdict(result: dict) -> list[str]:
    """What went wrong, for people (empty: the soak held)."""
    problems = []
    if not result["completed"]:
        problems.append(f"the flight did not complete: {result['failure']}")
    ls = result["lockstep"]
    if ls["misses"] != 0 or ls["sensor_resends_running"] != 0:
        problems.append(f"lockstep stalled: {ls['misses']} answers missed, "
                        f"{ls['sensor_resends_running']} HIL steps resent")
    if not result["truth"]["complete"]:
        problems.append(f"truth log incomplete: {result['truth']}")
    return problems


def print_soak(result: dict) -> None:
    sim_min = (result["sim_time_s"] or 0.0) / 60.0
    wall_min = (result["wall_time_s"] or 0.0) / 60.0
    print(f"\nsoak: {result['follower']} on the {result['path']}, {result['laps']} laps, {sim_min:.1f} simulated min "
          f"in {wall_min:.1f} wall min ({result['realtime_factor'] or 0:.1f}× real time), lockstep")
    print(f"{'process':<10} {'RSS start':>10} {'warm-up':>9} {'end':>9} {'peak':>9} {'growth after warm-up':>22}")
    for name, m in result["memory"].items():
        print(f"{name:<10} {m['start_mb']:7.1f} MB {m['warm_mb']:6.1f} MB {m['end_mb']:6.1f} MB {m['peak_mb']:6.1f} MB "
              f"{m['growth_mb']:+9.2f} MB ({m['growth_percent']:+.1f} %)")
    ls, tr = result["lockstep"], result["truth"]
    print(f"lockstep: {ls['answered']} answers, {ls['misses']} missed; HIL steps resent while running: "
          f"{ls['sensor_resends_running']}")
    verdict = "complete" if tr["complete"] else "INCOMPLETE"
    print(f"truth log: {tr['rows']} rows for {tr['hil_steps']} HIL steps, t {tr['first_t_s']:.3f} → "
          f"{tr['last_t_s']:.3f} s, {tr['gaps']} gaps, {tr['not_increasing']} not increasing: {verdict}")
    for problem in soak_verdict(result):
        print(f"FAILED: {problem}")


def run_soak(args) -> int:
    result = soak_flight(args.sim_minutes, Path(args.out) / "soak")
    print_soak(result)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(result, indent=2))
    return 1 if soak_verdict(result) else 0
