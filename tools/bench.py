"""``quadpath bench``: performance figures, measured side by side in one run.

* in interleaved rounds, the real-time factor of the physics alone (the simulator's HIL step, in
  process) and of a one-lap lockstep helix flight per follower (all three processes), and their
  ratio: how close the chain comes to the speed of its own physics;
* where each process spends its wall time per HIL tick, from the counters every program keeps
  (quadpath_interfaces.tick_costs);
* the simulator's bound on that ratio: the ratio the chain would reach if the autopilot and the
  guidance answered in no time at all, the physics alone over the simulator's own work per tick
  (everything in its loop but the wait for the autopilot) — no faster autopilot can pass it;
* with ``--extras``: µs per 1 ms RK4 step (the simulator's, its readable reference, the same step
  on small numpy arrays), and one NLGL lap with HEARTBEAT-only GCS streams and with sleep-only waits.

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
from sitl.simulation import InitialState, Simulation
from sitl.wind import make_wind
from tools.campaign import on_run_clock
from tools.flight import FlightConfig, fly

if TYPE_CHECKING:
    from tools.runner import RunOutcome

COMPUTE_ROUNDS = 5  # interleaved timing rounds of every follower and the dynamics; the best one counts
PHYSICS_BENCH_STEPS = 5000  # dynamics steps timed per round


def physics_us_per_step(steps: int = 20000, reference: bool = False) -> float:
    """µs per 1 ms RK4 step of the simulator (``reference``: its readable reference_step)."""
    af = load_airframe()
    q = Quadrotor(af)
    q.place(z=3.0)
    q.motors.command([af.hover_percent + 1.0, af.hover_percent, af.hover_percent - 1.0, af.hover_percent])
    step = q.reference_step if reference else q.step
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(steps):
            step()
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


def physics_alone_rtf(wall_s: float = 1.5, wind: str = "none") -> float:
    """Real-time factor of the simulator's physics alone: HIL steps (wind + four 1 ms RK4 steps) of a
    hovering vehicle, nothing else, for about ``wall_s`` of wall time (in ``wind``: sitl.wind's spellings)."""
    af = load_airframe()
    sim = Simulation(af, make_wind(wind, 0))
    sim.place(InitialState(down=-3.0, airborne=True))
    sim.apply_actuators([af.hover_percent / 100.0] * 4, True)
    steps, t0 = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - t0) < wall_s:
        for _ in range(50):
            sim.advance()
        steps += 50
    return steps * sim.hil_period_us * 1e-6 / elapsed


#: the per-tick breakdown: each process's summary in the run folder, with its ``tick_costs``
PROCESSES = (("sitl", "sitl.json"), ("autopilot", "autopilot.json"), ("guidance", "guidance.json"))


def tick_breakdown(run_dir: Path) -> dict:
    """µs per HIL tick for every activity of every process of one flight (their own counters); none
    when the simulator left no summary (a flight that failed early: the other rounds still count)."""
    try:
        ticks = json.loads((run_dir / "sitl.json").read_text())["tick_costs"]["ticks"]
    except (OSError, ValueError, KeyError, TypeError):
        return {}
    out = {}
    for name, filename in PROCESSES:
        try:
            doc = json.loads((run_dir / filename).read_text())
        except (OSError, ValueError):
            continue
        totals = (doc.get("tick_costs") or {}).get("total_s") or {}
        out[name] = {a: v / ticks * 1e6 for a, v in totals.items()} if ticks else {}
    return out


def hil_period_us(run_dir: Path) -> float | None:
    """The flight's HIL step in µs, from the simulator's summary (simulated time over steps)."""
    try:
        doc = json.loads((run_dir / "sitl.json").read_text())
        return doc["sim_time_s"] * 1e6 / doc["hil_steps"]
    except (OSError, ValueError, KeyError, TypeError, ZeroDivisionError):
        return None


def simulator_bound(sitl_us_per_tick: dict, period_us: float | None, physics_rtf: float) -> float | None:
    """The chain/physics ratio with an autopilot and guidance that take no time: the chain would then
    step as fast as the simulator's own loop (all its activities but ``wait``)."""
    own_us = sum(us for activity, us in sitl_us_per_tick.items() if activity != "wait")
    if not own_us or not period_us or not physics_rtf:
        return None
    return period_us / own_us / physics_rtf


def run_bench(args) -> int:
    """Interleaved rounds: physics alone, then a one-lap lockstep flight per follower; the ratio of
    each flight's real-time factor to the physics-alone factor of its own round."""
    out_dir = Path(args.out)
    signing_key = str(Path(args.signing_key).resolve()) if getattr(args, "signing_key", None) else None
    rounds: list[dict] = []
    failed = []
    for r in range(args.rounds):
        row = {"physics_rtf": physics_alone_rtf(), "flights": {}}
        for follower in args.followers:
            run_dir = out_dir / f"round{r}" / follower
            m = fly(FlightConfig(follower=follower, laps=1, signing_key=signing_key), run_dir)
            if not m.get("completed"):
                failed.append(follower)
            row["flights"][follower] = {"rtf": m.get("realtime_factor"), "sim_time_s": m.get("sim_time_s"),
                                        "wall_time_s": m.get("wall_time_s"),
                                        "compute_us_mean": m.get("compute_us_mean"), "ticks": tick_breakdown(run_dir),
                                        "hil_period_us": hil_period_us(run_dir)}
            print(f"round {r + 1}/{args.rounds}  {follower:<24} {m.get('realtime_factor') or 0:6.1f}× real time "
                  f"(physics alone {row['physics_rtf']:.1f}×)", flush=True)
        row["physics_rtf_after"] = physics_alone_rtf()
        rounds.append(row)
    results = {"rounds": rounds, "followers": summarise(rounds, args.followers), "signed": signing_key is not None}
    print_ratio_table(results)
    print_breakdown(results)
    if args.extras:
        results.update(extras(out_dir))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2))
    return 1 if failed else 0


def summarise(rounds: list[dict], followers: list[str]) -> dict:
    """Per follower: the median over rounds of the chain's factor, of its round's physics factor (the
    mean of the measurements before and after the round) and of their ratio; the breakdown averaged."""
    out = {}
    for f in followers:
        chain, physics, ratio, bound = [], [], [], []
        for row in rounds:
            flight = row["flights"][f]
            rtf = flight["rtf"]
            phys = 0.5 * (row["physics_rtf"] + row["physics_rtf_after"])
            if rtf:
                chain.append(rtf)
                physics.append(phys)
                ratio.append(rtf / phys)
                b = simulator_bound(flight["ticks"].get("sitl", {}), flight.get("hil_period_us"), phys)
                if b is not None:
                    bound.append(b)
        ticks: dict = {}
        for row in rounds:
            for proc, acts in row["flights"][f]["ticks"].items():
                for a, us in acts.items():
                    ticks.setdefault(proc, {}).setdefault(a, []).append(us)
        out[f] = {"chain_rtf": _median(chain), "physics_rtf": _median(physics), "ratio": _median(ratio),
                  "ratio_range": [min(ratio), max(ratio)] if ratio else None, "simulator_bound": _median(bound),
                  "us_per_tick": {p: {a: sum(v) / len(v) for a, v in acts.items()} for p, acts in ticks.items()}}
    return out


def _median(values: list[float]) -> float | None:
    if not values:
        return None
    v = sorted(values)
    mid = len(v) // 2
    return v[mid] if len(v) % 2 else 0.5 * (v[mid - 1] + v[mid])


def print_ratio_table(results: dict) -> None:
    print()
    if results.get("signed"):
        print("every link MAVLink 2 signed (--signing-key), but the HIL link, which PX4 does not sign either")
    print(f"{'follower':<24} {'chain ×':>8} {'physics ×':>10} {'ratio':>6} {'range':>12} {'sitl bound':>11}")
    for f, v in results["followers"].items():
        lo, hi = v["ratio_range"] or (0.0, 0.0)
        bound = "-" if v.get("simulator_bound") is None else f"{v['simulator_bound']:.2f}"
        print(f"{f:<24} {v['chain_rtf'] or 0:8.1f} {v['physics_rtf'] or 0:10.1f} {v['ratio'] or 0:6.2f} "
              f"{lo:5.2f}–{hi:<5.2f} {bound:>11}")
    print("(sitl bound: the ratio if the autopilot and guidance answered in no time: physics alone over the "
          "simulator's own work per tick)")


def print_breakdown(results: dict) -> None:
    """µs of wall time per HIL tick (4 ms simulated), by process and activity."""
    for f, v in results["followers"].items():
        print(f"\n{f}: µs of wall time per HIL tick")
        for proc, acts in v["us_per_tick"].items():
            total = sum(acts.values())
            cells = "  ".join(f"{a} {us:.0f}" for a, us in acts.items())
            print(f"  {proc:<10} {total:6.0f}  = {cells}")


def extras(out_dir: Path) -> dict:
    """The older side-by-side figures: the plain-float physics against numpy, and what the GCS
    streams and the spinning waits are worth (one NLGL lap each way)."""
    results: dict = {"physics_us_per_step": physics_us_per_step(),
                     "physics_reference_us_per_step": physics_us_per_step(reference=True),
                     "physics_numpy_us_per_step": numpy_physics_us_per_step()}
    results["physics_numpy_ratio"] = results["physics_numpy_us_per_step"] / results["physics_us_per_step"]
    print(f"\nphysics: {results['physics_us_per_step']:.1f} µs per 1 ms step "
          f"(the readable reference step: {results['physics_reference_us_per_step']:.1f} µs; "
          f"numpy arrays: {results['physics_numpy_us_per_step']:.1f} µs, ×{results['physics_numpy_ratio']:.0f})")
    runs = {"default": FlightConfig(follower="nlgl", laps=1),
            "heartbeat_only_gcs": FlightConfig(follower="nlgl", laps=1, gcs_streams=False),
            "sleep_only_waits": FlightConfig(follower="nlgl", laps=1, spin_us=0.0)}
    rtf = {name: fly(cfg, out_dir / f"nlgl-{name}").get("realtime_factor") for name, cfg in runs.items()}
    results["nlgl_variants_rtf"] = rtf
    print("NLGL one lap: " + ", ".join(f"{k} {v or 0:.1f}×" for k, v in rtf.items()))
    return results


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
        """Samples [i0, i1) of the track, from its truth log, at the follower's own rate.  A run on a
        warm stack logs the stack's time (the second run starts where the first ended); its track is
        on the run's own clock (from its reset), so the log is read on that clock too."""
        job, record = outcome.job, outcome.record
        truth, _ = on_run_clock(TruthLog.read(job.run_dir / "truth.bin"), record)
        t_lo, t_hi = outcome.track.t[i0], outcome.track.t[i1 - 1]
        rows = np.nonzero((truth["t"] >= t_lo - 1e-9) & (truth["t"] <= t_hi + 1e-9))[0]
        if not len(rows):
            raise ValueError(f"{job.follower}: no truth rows within the track's [{t_lo:g}, {t_hi:g}] s")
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
