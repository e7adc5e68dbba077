"""``quadpath bench``: performance figures, measured side by side in one run.

* physics: µs per 1 ms RK4 step of the vehicle model (in process, plain float math), and the same
  step written with small numpy arrays, for the ratio that justifies the plain-float hot loop;
* the lockstep real-time factor of a full one-lap helix flight per follower (all three processes);
* the cost of the GCS telemetry streams: one NLGL lap with PX4's default GCS streams and with
  HEARTBEAT only.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from quadpath_interfaces.airframe import load_airframe
from sitl.dynamics import Quadrotor
from tools.flight import FlightConfig, fly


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
        u, v, w, p, qq, r, phi, th, psi = s[[0, 1, 2, 6, 7, 8, 9, 10, 11]]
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


