"""``quadpath bench``: performance figures, measured side by side in one run.

* physics: µs per 1 ms RK4 step of the vehicle model (in process, plain float math), and the same
  step written with small numpy arrays, for the ratio that justifies the plain-float hot loop;
* the lockstep real-time factor of a full one-lap helix flight per follower (all three processes);
* the cost of the GCS telemetry streams: one NLGL lap with PX4's default GCS streams and with
  HEARTBEAT only.

And Table 6's computational effort for the experiments: a follower replayed on a measured lap's
states (``Replay``) against the dynamics step (``computational_effort``).
"""

from __future__ import annotations

import gc
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from guidance.registry import build_course, make_follower
from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.flight_record import PathSpec
from quadpath_interfaces.records import VehicleState
from quadpath_interfaces.truth import TruthLog
from sitl.dynamics import Quadrotor
from tools.flight import FlightConfig, fly

if TYPE_CHECKING:
    from tools.pool import RunOutcome

COMPUTE_ROUNDS = 5  # interleaved timing rounds of every follower and the dynamics; the best one counts
PHYSICS_BENCH_STEPS = 5000  # dynamics steps timed per round


def physics_us_per_step(steps: int = 20000) -> float:
    af = load_airframe()
    q = Quadrotor(af)
    q.place(z=3.0)
    q.motors.command([af.hover_percent + 1.0, af.hover_percent, af.hover_percent - 1.0, af.hover_percent])
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(steps):
            q.step()
        best = min(best, (time.perf_counter() - t0) / steps)
    return best * 1e6


def numpy_physics_us_per_step(steps: int = 5000) -> float:
    """The same RK4 step on 12-element numpy arrays (the style the plain-float code replaces)."""
    af = load_airframe()
    q = Quadrotor(af)
    q.place(z=3.0)
    wrench = q.wrench([af.hover_rpm] * 4)
    m, g = af.mass, af.gravity
    j = np.array(af.inertia)

    def f(s):
        phi, th, psi = s[[9, 10, 11]]
        cf, sf, ct, st, cs, ss = np.cos(phi), np.sin(phi), np.cos(th), np.sin(th), np.cos(psi), np.sin(psi)
        rot = np.array([[cs * ct, cs * st * sf - ss * cf, cs * st * cf + ss * sf],
                        [ss * ct, ss * st * sf + cs * cf, ss * st * cf - cs * sf],
                        [-st, ct * sf, ct * cf]])
        vel, om = s[0:3], s[6:9]
        acc = np.array([0.0, 0.0, wrench[0] / m]) - g * rot[2] - np.cross(om, vel)
        dom = (np.array(wrench[1:4]) - np.cross(om, j * om)) / j
        h = np.array([[1, sf * st / ct, cf * st / ct], [0, cf, -sf], [0, sf / ct, cf / ct]])
        return np.concatenate((acc, rot @ vel, dom, h @ om))

    s = np.array(q.body.as_tuple())
    dt = 0.001
    t0 = time.perf_counter()
    for _ in range(steps):
        k1 = f(s)
        k2 = f(s + 0.5 * dt * k1)
        k3 = f(s + 0.5 * dt * k2)
        k4 = f(s + dt * k3)
        s = s + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return (time.perf_counter() - t0) / steps * 1e6


def run_bench(args) -> int:
    out_dir = Path(args.out)
    results: dict = {"physics_us_per_step": physics_us_per_step(),
                     "physics_numpy_us_per_step": numpy_physics_us_per_step()}
    results["physics_numpy_ratio"] = results["physics_numpy_us_per_step"] / results["physics_us_per_step"]
    print(f"physics: {results['physics_us_per_step']:.1f} µs per 1 ms step "
          f"(numpy arrays: {results['physics_numpy_us_per_step']:.1f} µs, ×{results['physics_numpy_ratio']:.0f})")
    flights = {}
    print(f"{'follower':>24} {'sim s':>7} {'wall s':>7} {'× real time':>12} {'compute µs':>11}")
    for follower in args.followers:
        m = fly(FlightConfig(follower=follower, laps=1), out_dir / follower)
        flights[follower] = {k: m.get(k) for k in ("completed", "sim_time_s", "wall_time_s", "realtime_factor",
                                                    "compute_us_mean", "follower_rate_hz")}
        print(f"{follower:>24} {m.get('sim_time_s', 0):7.1f} {m.get('wall_time_s', 0):7.1f} "
              f"{m.get('realtime_factor') or 0:12.1f} {m.get('compute_us_mean') or 0:11.1f}", flush=True)
    results["lockstep_one_lap"] = flights
    if "nlgl" in flights and flights["nlgl"]["compute_us_mean"]:
        base = flights["nlgl"]["compute_us_mean"]
        results["computational_effort_vs_nlgl"] = {f: (v["compute_us_mean"] or 0) / base for f, v in flights.items()}
    quiet = fly(FlightConfig(follower="nlgl", laps=1, gcs_streams=False), out_dir / "nlgl-quiet-gcs")
    results["gcs_streams"] = {"default_rtf": flights.get("nlgl", {}).get("realtime_factor"),
                              "heartbeat_only_rtf": quiet.get("realtime_factor")}
    print(f"GCS streams: default {results['gcs_streams']['default_rtf'] or 0:.1f}×, "
          f"HEARTBEAT only {quiet.get('realtime_factor') or 0:.1f}× real time")
    sleepy = fly(FlightConfig(follower="nlgl", laps=1, spin_us=0.0), out_dir / "nlgl-no-spin")
    results["spin_wait"] = {"spin_200us_rtf": flights.get("nlgl", {}).get("realtime_factor"),
                            "sleep_only_rtf": sleepy.get("realtime_factor")}
    print(f"lockstep waits: poll 200 µs first {results['spin_wait']['spin_200us_rtf'] or 0:.1f}×, "
          f"always sleep {sleepy.get('realtime_factor') or 0:.1f}× real time")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
    return 0 if all(v["completed"] for v in flights.values()) else 1


# --- computational effort (Table 6, last column) ----------------------------------------------------
@dataclass
class Replay:
    """The states of a measured lap, to time a follower on them in this process.  In flight the calls
    share two cores with the simulator, the autopilot and another stack, so their timing says more
    about the machine than about the algorithm."""

    follower: str
    params: dict
    path_spec: PathSpec
    airframe: str
    states: list

    @classmethod
    def of(cls, outcome: RunOutcome, i0: int, i1: int) -> Replay:
        """Samples [i0, i1) of the track, from its truth log, at the follower's own rate."""
        job, record = outcome.job, outcome.record
        truth = TruthLog.read(job.run_dir / "truth.bin")
        t_lo, t_hi = outcome.track.t[i0], outcome.track.t[i1 - 1]
        rows = np.nonzero((truth["t"] >= t_lo - 1e-9) & (truth["t"] <= t_hi + 1e-9))[0]
        sample_period = float(np.median(np.diff(truth["t"])))
        stride = max(1, round(1.0 / (record.rate_hz * sample_period)))
        c = {k: truth[k] for k in ("t", "north", "east", "down", "u", "v", "w", "p", "q", "r", "roll", "pitch", "yaw")}
        states = [VehicleState.from_ned(c["t"][i], (c["north"][i], c["east"][i], c["down"][i]),
                                        (c["u"][i], c["v"][i], c["w"][i]), (c["p"][i], c["q"][i], c["r"][i]),
                                        (c["roll"][i], c["pitch"][i], c["yaw"][i])) for i in rows[::stride]]
        return cls(job.follower, record.params, record.path_spec, job.airframe, states)

    def us_per_call(self) -> float:
        """One pass through a fresh follower, µs per ``update``."""
        follower = make_follower(self.follower, build_course(self.path_spec), self.params,
                                 load_airframe(self.airframe))
        follower.reset(self.states[0])
        update = follower.update
        gc.collect()
        gc.disable()  # a collection in the middle of one follower's pass would be charged to it alone
        try:
            t0 = time.perf_counter_ns()
            for s in self.states:
                update(s)
            return (time.perf_counter_ns() - t0) / len(self.states) / 1e3
        finally:
            gc.enable()


def computational_effort(outcomes: list[RunOutcome], rows: dict[str, dict]) -> dict:
    """Table 6's last column the paper's way: control time over dynamics time, normalised to NLGL.
    The followers and the dynamics step are timed in interleaved rounds, so a busy moment of the
    machine falls on all of them alike; each keeps its best round."""
    replays = {o.job.follower: Replay.of(o, *rows[o.job.follower]["window"]) for o in outcomes
               if "window" in rows.get(o.job.follower, {})}
    best = dict.fromkeys(replays, math.inf)
    physics_us = math.inf
    for _ in range(COMPUTE_ROUNDS):
        # the divisor: one 1 ms RK4 step of the vehicle dynamics, as `quadpath bench` times it
        physics_us = min(physics_us, physics_us_per_step(PHYSICS_BENCH_STEPS))
        for f, replay in replays.items():
            best[f] = min(best[f], replay.us_per_call())
    out = {"physics_us_per_step": physics_us, "rounds": COMPUTE_ROUNDS, "followers": {}}
    for o in outcomes:
        f = o.job.follower
        if f not in replays:
            continue
        rate = o.record.rate_hz
        out["followers"][f] = {"us_per_call": best[f], "calls_timed": len(replays[f].states), "rate_hz": rate,
                               "us_per_sim_s": best[f] * rate, "ratio_to_dynamics": best[f] / physics_us,
                               "in_flight_us_per_call": rows[f].get("compute_us_in_flight")}
    base = out["followers"].get("nlgl", {}).get("us_per_call")
    for v in out["followers"].values():
        v["normalised"] = v["us_per_call"] / base if base else None
    out["reference"] = "nlgl" if base else None
    return out
