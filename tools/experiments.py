"""``quadpath experiment``: the survey's simulation campaigns (§5), flown on running stacks.

* **steady** (§5.2, Table 6, Fig. 7): each follower from hover at the path start, facing along the
  path, for two laps; the second lap is measured (lap time, mean distance, mean |yaw error|, mean
  speed) and each follower's computation time per call is benchmarked (normalised to 3D-NLGL = 1).
* **transient-x** (§5.3, Figs 8-10): start at x = 0.5 k m (k = 1..12), y = 0, z = 3 m; the
  indicators of eqs. (47)-(50) against each follower's own steady-state distance d_ss.
* **transient-yaw** (§5.3, Figs 11-13): start at the path start, yaw 0..180° in 22.5° steps.
* **wind** (§5.4, Table 7, Fig. 14): 100 s on the helix in the paper's time-varying wind, one seed
  for every follower.
* **evidence**: the runs behind the report's explanations of where we differ from the paper — a small
  linear body drag (paper-errata.md item 14), the printed readings of the misprints that move the yaw
  (items 3 and 11) and a sweep of the geometric followers' L / δ.

Runs are spread over ``--jobs`` stacks (``tools.campaign.CampaignStack``: sitl + autopilot +
``guidance --serve``), each driven by one thread; every run is lockstep, so which stack flies a run
changes nothing in its result.  Layout of ``--out DIR``::

    DIR/results.json, DIR/report.md         every campaign found in DIR, tables beside the paper's
    DIR/<campaign>/results.json             that campaign's runs, metrics, indicators and tables
    DIR/<campaign>/*.png                    its figures
    DIR/<campaign>/series/<run>.csv         per-run time series (t, x, y, z, γ, d, yaw error, speed, u_m)
    DIR/<campaign>/runs/<run>/              flight record and spec of each run (truth log: --keep-truth)

Frames: runs are specified in NED (``RunSpec``); everything measured is in the paper's frame,
(x, y, z) = (north, −east, −down), ψ_paper = −yaw_NED.
"""

from __future__ import annotations

import gc
import json
import logging
import math
import re
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, airframe_path, load_airframe
from guidance.followers import FOLLOWERS, follower_params, make_follower
from guidance.paths import Helix, path_from_description
from tools.bench import physics_us_per_step
from tools.campaign import CampaignStack, RunSpec, helix_description
from tools.metrics import PAPER_TABLE6, PAPER_TABLE7, Track
from quadpath_interfaces.frames import flip
from quadpath_interfaces.records import VehicleState
from quadpath_interfaces.frames import wrap_pi
from quadpath_interfaces.truth import TruthLog

log = logging.getLogger(__name__)

# --- the paper's experiments (§5) ---------------------------------------------------------------
HELIX = Helix()  # eq. (44): A = 3 m, 1 m of climb per radian, starting at 3 m
HELIX_RADIUS_M = HELIX.radius
PATH_START = HELIX.point(HELIX.gamma_start)  # (3, 0, 3) paper frame
TANGENT_YAW_DEG = math.degrees(HELIX.heading(HELIX.gamma_start))  # 90°: along the path at its start
GEOMETRIC = ("nlgl", "carrot")  # followers that face the VTP (Algorithms 3-4)

STEADY_LAPS = 2  # Table 6 is "one lap in steady state": fly two, measure the second
STEADY_DURATION_S = 90.0  # two laps take 75-82 s; the rest is margin for a slow follower
TRANSIENT_X0_STEP_M = 0.5  # x = 0.5 k ...
TRANSIENT_X0_COUNT = 12  # ... k = 1..12
TRANSIENT_YAW_STEP_DEG = 22.5
TRANSIENT_YAW_MAX_DEG = 180.0
# "one lap" (~40 s) is not always enough for the geometric followers' slowly decaying oscillation to
# settle below 10 d_ss (eq. 47); 60 s leaves every run a converged tail long enough to believe.
TRANSIENT_DURATION_S = 60.0
FIGURE_X0_M = (0.5, 6.0)  # Figs 9 and 10
FIGURE_YAW_DEG = (0.0, 180.0)  # Figs 12 and 13
CONVERGENCE_FACTOR = 10.0  # eq. (47): converged while d < 10 d_ss
# eq. (47) asks d < 10 d_ss for *all* later t; a run is finite, so a crossing in its last seconds is
# not evidence of convergence.  Require this much converged time before the run ends.
MIN_CONVERGED_TAIL_S = 5.0
# the first moments of a run, when a follower's first command replaces the hover command: the
# control-oriented followers jump there, and eq. (49)'s mean over a short convergence period shows it
START_KICK_S = 1.0
WIND_DURATION_S = 100.0  # §5.4
WIND_SEED = 1  # one wind history, the same for every follower
WIND_MODEL = {"model": "paper", "seed": WIND_SEED}
WIND_PERIOD_S = 10.0  # §5.4: magnitude and direction redrawn every 10 s
SETTLED_FRACTION = 0.5  # the quasi-static fit uses the second half of each wind period
ANYWHERE_DIFFERS_M = 0.01  # plot the whole-path distance of a follower when it differs by this much

# --- evidence runs (paper-errata.md) ------------------------------------------------------------
DRAG_N_PER_MPS = 0.07  # item 14: "of the order of 0.07 N per m/s", on each body axis
LOOKAHEAD_SWEEP_M = (0.5, 0.7, 0.85, 1.0)  # L (NLGL) and δ (CC) besides Table 4's 0.59
LOOKAHEAD_PARAM = {"nlgl": "lookahead_m", "carrot": "carrot_arc_m"}
PRINTED_VARIANTS = {  # misprints whose printed reading moves the steady yaw error (items 3 and 11)
    "backstepping": {"omega_vee": "printed"},
    "feedback-linearisation": {"yaw_rate_reference": "printed"},
}

COMPUTE_ROUNDS = 5  # interleaved timing rounds of every follower and the dynamics; the best one counts
PHYSICS_BENCH_STEPS = 5000  # dynamics steps timed per round
CSV_FORMAT = "%.9g"
CAMPAIGN_ORDER = ("steady", "transient-x", "transient-yaw", "wind", "evidence")
MAX_WALL_PER_SIM_S = 2.0  # a run slower than this (plus RUN_WALL_MARGIN_S) is declared stuck
RUN_WALL_MARGIN_S = 60.0
JOIN_POLL_S = 0.5  # the main thread wakes this often, so Ctrl-C is seen while the stacks fly


# --- initial states -------------------------------------------------------------------------------
def hover_spec(name: str, follower: str, position: tuple[float, float, float], yaw_deg: float,
               duration_s: float, params: dict | None = None, wind: dict | None = None) -> RunSpec:
    """A run from hover at ``position`` (paper frame) with yaw ``yaw_deg`` (paper frame)."""
    return RunSpec(name=name, follower=follower, position_ned=flip(*position), yaw_deg=-yaw_deg,
                   duration_s=duration_s, params=dict(params or {}), wind=wind, path=helix_description())


def vtp_facing_yaw_deg(follower: str, position: tuple[float, float, float], params: dict | None = None) -> float:
    """The yaw (paper frame, deg) that faces a geometric follower's VTP at ``position``, from the
    follower's own code: its first ``update`` from that state returns ψ_ref (line 8 / line 5)."""
    path = path_from_description(helix_description())
    f = make_follower(follower, path, follower_params(follower, overrides=params))
    state = VehicleState(0.0, *position, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.radians(TANGENT_YAW_DEG))
    f.reset(state)
    return math.degrees(f.update(state).yaw)


def transient_start_yaw_deg(follower: str, position: tuple[float, float, float]) -> float:
    """§5.3: 90° for BS and FL, facing the VTP for the geometric followers (least initial yaw error)."""
    return vtp_facing_yaw_deg(follower, position) if follower in GEOMETRIC else TANGENT_YAW_DEG


# --- the indicators of eqs. (47)-(50) ---------------------------------------------------------------
@dataclass(frozen=True)
class TransientIndicators:
    threshold_m: float  # 10 d_ss
    converged: bool
    t_conv_s: float | None  # eq. (47), from the run's start
    d_int_m_s: float | None  # eq. (48)
    c_eff_pct_per_s: float | None  # eq. (49), over [t_init, t_conv]
    gamma_conv_rad: float | None  # eq. (50): radians = arc in units of the radius A
    c_eff_run_pct_per_s: float | None  # eq. (49) over the whole run, for comparison

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def convergence_index(t: np.ndarray, d: np.ndarray, threshold: float,
                      min_tail_s: float = MIN_CONVERGED_TAIL_S) -> int | None:
    """Eq. (47): the first sample k with d < threshold at every sample from k on, or None if the run
    never gets there or ends less than ``min_tail_s`` after it."""
    above = np.nonzero(~(d < threshold))[0]  # NaN counts as not converged
    k = 0 if len(above) == 0 else int(above[-1]) + 1
    if k >= len(t) or t[-1] - t[k] < min_tail_s:
        return None
    return k


def distance_integral(t: np.ndarray, d: np.ndarray, k: int) -> float:
    """Eq. (48): ∫ d dt from the run's start to sample k (trapezoids)."""
    if k <= 0:
        return 0.0
    return float(np.sum(0.5 * (d[1:k + 1] + d[:k]) * np.diff(t[:k + 1])))


def control_effort(t: np.ndarray, commands: np.ndarray, i0: int, i1: int) -> float | None:
    """Eq. (49): mean over [t_i0, t_i1] of (Σ_i |du_mi/dt|) / 4, motor commands in %; the derivative
    is the finite difference between consecutive samples.  None when the window has no interval."""
    if i1 <= i0:
        return None
    du_dt = np.abs(np.diff(commands[i0:i1 + 1], axis=0)) / np.diff(t[i0:i1 + 1])[:, None]
    return float(np.mean(du_dt.sum(axis=1) / commands.shape[1]))


def transient_indicators(t: np.ndarray, d: np.ndarray, gamma: np.ndarray, commands: np.ndarray,
                         d_ss: float, factor: float = CONVERGENCE_FACTOR,
                         min_tail_s: float = MIN_CONVERGED_TAIL_S) -> TransientIndicators:
    """Eqs. (47)-(50) of one run; ``t`` from the run's start (t_init = t[0])."""
    t = np.asarray(t, dtype=float) - float(t[0])
    threshold = factor * d_ss
    c_run = control_effort(t, commands, 0, len(t) - 1)
    k = convergence_index(t, d, threshold, min_tail_s)
    if k is None:
        return TransientIndicators(threshold, False, None, None, None, None, c_run)
    return TransientIndicators(threshold, True, float(t[k]), distance_integral(t, d, k),
                               control_effort(t, commands, 0, k), float(gamma[k]), c_run)


# --- runs on a pool of stacks ------------------------------------------------------------------------
@dataclass
class Job:
    """One run of a campaign, with what the tables and figures need to know about it."""

    campaign: str
    follower: str
    condition: str  # human label of the initial condition or variant, e.g. "x0 = 0.5 m"
    value: float | None  # the swept quantity (x0 m, yaw deg, L m) or None
    spec: RunSpec
    run_dir: Path
    airframe: str = DEFAULT_AIRFRAME
    group: str = ""  # evidence: which question the run answers

    @property
    def name(self) -> str:
        return self.spec.name


@dataclass
class RunOutcome:
    job: Job
    wall_s: float
    record: dict = field(default_factory=dict)
    track: Track | None = None
    wind_force_ne: np.ndarray | None = None  # (n, 2) N, aligned with track.t
    failure: str | None = None

    @property
    def ok(self) -> bool:
        return self.failure is None and self.track is not None

    @property
    def t(self) -> np.ndarray:
        """Time from the run's start."""
        return self.track.t - self.track.t[0]


class _Slot:
    """One stack of the pool; restarted when a job needs another airframe or after a failure."""

    def __init__(self, root: Path, log_level: str):
        self.root = root
        self.log_level = log_level
        self.stack: CampaignStack | None = None
        self.airframe: str | None = None
        self.started: list[CampaignStack] = []  # every stack this slot brought up, for the record

    def ensure(self, airframe: str) -> CampaignStack:
        if self.stack is not None and self.airframe == airframe:
            return self.stack
        self.close()
        stack = CampaignStack(self.root / f"stack-{len(self.started) + 1}", airframe=airframe,
                              log_level=self.log_level)
        self.started.append(stack)
        stack.__enter__()
        self.stack, self.airframe = stack, airframe
        return stack

    def close(self) -> None:
        if self.stack is not None:
            stack, self.stack = self.stack, None
            stack.__exit__(None, None, None)


class StackPool:
    """``jobs`` stacks side by side, one thread each, kept up from campaign to campaign.

    A context manager: leaving it stops every process it started, whatever happened."""

    def __init__(self, root: Path, jobs: int, log_level: str = "WARNING"):
        if jobs < 1:
            raise ValueError("--jobs must be at least 1")
        self.slots = [_Slot(Path(root) / f"slot-{i}", log_level) for i in range(jobs)]
        self._stop = threading.Event()

    def __enter__(self) -> StackPool:
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        for slot in self.slots:
            try:
                slot.close()
            except Exception:  # stopping the other slots matters more than this error
                log.exception("stopping a stack")

    def run(self, jobs: list[Job], finished=None) -> list[RunOutcome]:
        """Fly ``jobs`` (grouped by airframe so stacks restart rarely); ``finished(outcome, done,
        total)`` is called once per run, under a lock.  Returns the outcomes in the jobs' order."""
        queue = deque(sorted(enumerate(jobs), key=lambda item: item[1].airframe))
        outcomes: list[RunOutcome | None] = [None] * len(jobs)
        lock = threading.Lock()
        done = [0]

        def work(slot: _Slot) -> None:
            while not self._stop.is_set():
                with lock:
                    if not queue:
                        return
                    index, job = queue.popleft()
                outcome = self._fly(slot, job)
                with lock:
                    outcomes[index] = outcome
                    done[0] += 1
                    if finished:
                        finished(outcome, done[0], len(jobs))

        threads = [threading.Thread(target=work, args=(slot,), name=f"stack-{i}", daemon=True)
                   for i, slot in enumerate(self.slots[:max(1, min(len(self.slots), len(jobs)))])]
        for th in threads:
            th.start()
        try:
            for th in threads:
                while th.is_alive():
                    th.join(JOIN_POLL_S)
        except BaseException:
            self._stop.set()  # the threads finish their current run; __exit__ stops the stacks
            raise
        return [o if o is not None else RunOutcome(jobs[i], 0.0, failure="not flown")
                for i, o in enumerate(outcomes)]

    @staticmethod
    def _fly(slot: _Slot, job: Job) -> RunOutcome:
        t0 = time.perf_counter()
        try:
            stack = slot.ensure(job.airframe)
            result = stack.run(job.spec, job.run_dir,
                               wall_timeout_s=RUN_WALL_MARGIN_S + MAX_WALL_PER_SIM_S * job.spec.duration_s)
        except Exception as exc:  # one broken run must not end a campaign; its stack is replaced
            log.error("run %s failed: %s", job.name, exc)
            try:
                slot.close()
            except Exception:
                log.exception("stopping a broken stack")
            return RunOutcome(job, time.perf_counter() - t0, failure=f"{type(exc).__name__}: {exc}")
        failure = result.record.get("failure")
        if result.track is None:
            failure = failure or "the follower never took over"
        wind = None
        if result.track is not None and job.spec.wind:
            rows = np.searchsorted(result.truth["t"], result.track.t)
            wind = result.truth.columns("wind_n", "wind_e")[rows]
        return RunOutcome(job, time.perf_counter() - t0, result.record, result.track, wind, failure)


# --- per-run output ------------------------------------------------------------------------------
SERIES_COLUMNS = ("t_s", "x_m", "y_m", "z_m", "gamma_rad", "distance_m", "yaw_error_deg", "speed_mps",
                  "u_m1_pct", "u_m2_pct", "u_m3_pct", "u_m4_pct")


def write_series_csv(outcome: RunOutcome, path: Path) -> None:
    """The run's time series, paper frame, t from the run's start (plus the wind force if any)."""
    tr = outcome.track
    columns = [outcome.t, tr.position, tr.gamma, tr.distance, np.degrees(tr.yaw_error), tr.speed, tr.commands]
    names = list(SERIES_COLUMNS)
    if outcome.wind_force_ne is not None:
        columns.append(outcome.wind_force_ne)
        names += ["wind_north_n", "wind_east_n"]
    table = np.column_stack([np.asarray(c, dtype=float).reshape(len(tr), -1) for c in columns])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt=CSV_FORMAT)


def last_lap_slice(track: Track, laps: int) -> tuple[int, int] | None:
    """Samples [i0, i1) of lap ``laps`` counted from the path start, as ``Track.laps`` counts them."""
    start, lap = track.path.gamma_start, track.path.lap_gamma
    i0 = 0 if laps == 1 else track.index_at_gamma(start + (laps - 1) * lap)
    i1 = track.index_at_gamma(start + laps * lap)
    return None if i0 is None or i1 is None else (i0, i1)


def steady_row(outcome: RunOutcome) -> dict:
    """Table 6's columns (and a few more) over the measured lap of a steady run."""
    if not outcome.ok:
        return {"failure": outcome.failure}
    window = last_lap_slice(outcome.track, STEADY_LAPS)
    if window is None:
        return {"failure": f"fewer than {STEADY_LAPS} laps in {outcome.job.spec.duration_s:g} s"}
    i0, i1 = window
    row = outcome.track.segment(i0, i1)
    xy = outcome.track.position[i0:i1, :2]
    row["mean_radial_offset_m"] = float(np.mean(np.hypot(xy[:, 0], xy[:, 1]) - HELIX_RADIUS_M))
    row["compute_us_in_flight"] = outcome.record.get("compute", {}).get("mean_us")
    row["window"] = [i0, i1]
    return row


def nearest_anywhere(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """Distance and yaw error (rad) to the closest point of the *whole* path, for comparison with
    the track's forward-only closest point (Algorithms 3-4's search, which ``Track`` uses): a vehicle
    pushed backwards along the path keeps its forward-only γ, and its distance to that point grows
    faster than its distance to the path."""
    path = track.path
    n = len(track)
    distance, heading = np.empty(n), np.empty(n)
    for i, p in enumerate(track.position):
        c = path.closest((float(p[0]), float(p[1]), float(p[2])))
        distance[i], heading[i] = c.distance, path.heading(c.gamma)
    yaw = track.yaw_error + np.array([path.heading(float(g)) for g in track.gamma])  # the vehicle's yaw
    return distance, wrap_pi(yaw - heading)


def wind_sensitivity(outcome: RunOutcome) -> dict:
    """How a follower gives way to a steady force: least-squares slopes, over the settled half of
    each wind period, of the radial offset ρ − A against the radial wind acceleration F_r/m, and of
    the horizontal speed along the path minus V_path against the tangential one F_t/m.  For FL the
    model-based outputs do not see the force, and eq. (43)'s chains settle at ξ11 = −K13 ξ13 / K11,
    η12 − V = K33 η13 / K32 with ξ13, η13 = −(the force's acceleration): slopes K13/K11 (s²) and
    K33/K32 (s) (report.md, Table 7)."""
    tr = outcome.track
    t = outcome.t
    mass = load_airframe(outcome.job.airframe).mass
    x, y = tr.position[:, 0], tr.position[:, 1]
    phi = np.arctan2(y, x)
    e_r = np.stack((np.cos(phi), np.sin(phi)), axis=1)
    e_t = np.stack((-np.sin(phi), np.cos(phi)), axis=1)  # the direction of increasing γ
    force = np.stack((outcome.wind_force_ne[:, 0], -outcome.wind_force_ne[:, 1]), axis=1)  # paper frame
    velocity = np.stack((np.gradient(x, t), np.gradient(y, t)), axis=1)
    a_r, a_t = np.sum(force * e_r, axis=1) / mass, np.sum(force * e_t, axis=1) / mass
    settled = (t % WIND_PERIOD_S) >= SETTLED_FRACTION * WIND_PERIOD_S
    v_path = float(outcome.record.get("params", {}).get("v_path_mps", follower_params(outcome.job.follower)["v_path_mps"]))
    radial = np.hypot(x, y) - HELIX_RADIUS_M
    along = np.sum(velocity * e_t, axis=1) - v_path

    def slope(u, v):
        u, v = u[settled], v[settled]
        return float(np.polyfit(u, v, 1)[0]) if len(u) > 2 and np.ptp(u) > 0 else None

    return {"radial_offset_per_wind_accel_s2": slope(a_r, radial),
            "speed_deficit_per_wind_accel_s": slope(a_t, along)}


def fl_static_response(airframe: str = DEFAULT_AIRFRAME) -> dict:
    """What eq. (43) with Table 4's gains predicts for a steady force FL does not model (see
    ``wind_sensitivity``): the slopes, and the headwind that cancels V_path, m V_path K32 / K33."""
    k = follower_params("feedback-linearisation")
    radial, speed = k["k13"] / k["k11"], k["k33"] / k["k32"]
    return {"radial_offset_per_wind_accel_s2": radial, "speed_deficit_per_wind_accel_s": speed,
            "stall_headwind_n": load_airframe(airframe).mass * k["v_path_mps"] / speed,
            "v_path_mps": k["v_path_mps"]}


def run_summary(outcome: RunOutcome, csv_path: Path | None, out_dir: Path) -> dict:
    job = outcome.job
    return {"name": job.name, "follower": job.follower, "condition": job.condition, "value": job.value,
            "group": job.group or None, "airframe": Path(job.airframe).stem, "params": job.spec.params,
            "position_ned": list(job.spec.position_ned), "yaw_ned_deg": job.spec.yaw_deg,
            "duration_s": job.spec.duration_s, "wind": job.spec.wind, "ok": outcome.ok, "failure": outcome.failure,
            "wall_s": round(outcome.wall_s, 2), "variants": outcome.record.get("variants"),
            "compute_us": outcome.record.get("compute"),
            "csv": str(csv_path.relative_to(out_dir)) if csv_path else None,
            "run_dir": str(job.run_dir.relative_to(out_dir))}


# --- computational effort (Table 6, last column) ----------------------------------------------------
@dataclass
class Replay:
    """The states of a measured lap, to time a follower on them in this process.  In flight the calls
    share two cores with the simulator, the autopilot and another stack, so their timing says more
    about the machine than about the algorithm."""

    follower: str
    params: dict
    path_spec: dict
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
        stride = max(1, round(1.0 / (float(record["rate_hz"]) * sample_period)))
        c = {k: truth[k] for k in ("t", "north", "east", "down", "u", "v", "w", "p", "q", "r", "roll", "pitch", "yaw")}
        states = [VehicleState.from_ned(c["t"][i], (c["north"][i], c["east"][i], c["down"][i]),
                                        (c["u"][i], c["v"][i], c["w"][i]), (c["p"][i], c["q"][i], c["r"][i]),
                                        (c["roll"][i], c["pitch"][i], c["yaw"][i])) for i in rows[::stride]]
        return cls(job.follower, record["params"], record["path_spec"], job.airframe, states)

    def us_per_call(self) -> float:
        """One pass through a fresh follower, µs per ``update``."""
        follower = make_follower(self.follower, path_from_description(self.path_spec), self.params,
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
        rate = float(o.record["rate_hz"])
        out["followers"][f] = {"us_per_call": best[f], "calls_timed": len(replays[f].states), "rate_hz": rate,
                               "us_per_sim_s": best[f] * rate, "ratio_to_dynamics": best[f] / physics_us,
                               "in_flight_us_per_call": rows[f].get("compute_us_in_flight")}
    base = out["followers"].get("nlgl", {}).get("us_per_call")
    for v in out["followers"].values():
        v["normalised"] = v["us_per_call"] / base if base else None
    out["reference"] = "nlgl" if base else None
    return out


# --- campaigns --------------------------------------------------------------------------------------
@dataclass
class Context:
    out: Path
    followers: list[str]
    pool: StackPool
    results: dict = field(default_factory=dict)  # campaign name -> its results (this run or DIR's)
    d_ss: dict[str, float] | None = None  # given instead of the steady campaign's (tests, what-ifs)
    t_start: float = field(default_factory=time.perf_counter)

    def steady_distance(self) -> dict[str, float]:
        """d_ss of eq. (47): each follower's mean distance in the steady campaign's measured lap."""
        if self.d_ss is not None:
            return dict(self.d_ss)
        table = self.results.get("steady", {}).get("table6", {})
        return {f: v["ours"]["mean_distance_m"] for f, v in table.items()
                if v.get("ours", {}).get("mean_distance_m") is not None}


class Campaign:
    name = ""
    title = ""
    needs_steady = False

    def jobs(self, ctx: Context, out: Path) -> list[Job]:
        raise NotImplementedError

    def key_figure(self, ctx: Context, outcome: RunOutcome) -> str:
        if not outcome.ok:
            return "FAILED " + str(outcome.failure)[:60]
        return f"mean d {np.mean(outcome.track.distance):.4f} m"

    def analyse(self, ctx: Context, out: Path, outcomes: list[RunOutcome], runs: list[dict]) -> dict:
        raise NotImplementedError

    # one campaign, start to end
    def run(self, ctx: Context) -> dict:
        out = ctx.out / self.name
        out.mkdir(parents=True, exist_ok=True)
        jobs = self.jobs(ctx, out)
        t0 = time.perf_counter()
        print(f"{self.name}: {len(jobs)} runs on {min(len(ctx.pool.slots), len(jobs))} stack(s)", file=sys.stderr,
              flush=True)

        def finished(o: RunOutcome, done: int, total: int) -> None:
            elapsed = time.perf_counter() - ctx.t_start
            print(f"  {self.name:<13} {done:>3}/{total:<3} {o.job.follower:<22} {o.job.condition:<24} "
                  f"{self.key_figure(ctx, o):<34} {o.wall_s:5.1f} s  [{elapsed // 60:.0f}:{elapsed % 60:04.1f}]",
                  file=sys.stderr, flush=True)

        outcomes = ctx.pool.run(jobs, finished)
        runs = []
        for o in outcomes:
            csv = out / "series" / f"{o.job.name}.csv" if o.track is not None else None
            if csv:
                write_series_csv(o, csv)
            runs.append(run_summary(o, csv, ctx.out))
        results = {"campaign": self.name, "title": self.title, "followers": ctx.followers, "runs": runs,
                   "jobs": len(ctx.pool.slots)}
        results.update(self.analyse(ctx, out, outcomes, runs))
        results["wall_time_s"] = time.perf_counter() - t0
        results["failed_runs"] = [r["name"] for r in runs if not r["ok"]]
        (out / "results.json").write_text(json.dumps(results, indent=2, default=_json_default))
        return results


def _json_default(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")


class SteadyCampaign(Campaign):
    name = "steady"
    title = "Steady state: one lap after one lap of settling (§5.2, Table 6, Fig. 7)"

    def jobs(self, ctx, out):
        return [Job(self.name, f, "path start, hover", None,
                    hover_spec(f"steady-{f}", f, PATH_START, TANGENT_YAW_DEG, STEADY_DURATION_S), out / "runs" / f)
                for f in ctx.followers]

    def key_figure(self, ctx, outcome):
        row = steady_row(outcome)
        if "failure" in row:
            return "FAILED " + str(row["failure"])[:60]
        return f"lap {row['lap_time_s']:.2f} s, d {row['mean_distance_m']:.2g} m"

    def analyse(self, ctx, out, outcomes, runs):
        from tools import plots

        rows = {o.job.follower: steady_row(o) for o in outcomes}
        for run, o in zip(runs, outcomes):
            run["steady"] = rows[o.job.follower]
        effort = computational_effort(outcomes, rows)
        table = {}
        for f, row in rows.items():
            ours = {k: row.get(k) for k in ("lap_time_s", "mean_distance_m", "mean_abs_yaw_error_deg",
                                            "mean_speed_mps", "max_distance_m", "mean_yaw_error_deg",
                                            "mean_radial_offset_m", "control_effort")}
            ours["computational_effort"] = effort["followers"].get(f, {}).get("normalised")
            table[f] = {"ours": ours, "paper": PAPER_TABLE6.get(f)}
        figures = []
        by_f = {o.job.follower: o for o in outcomes if o.ok and "window" in rows[o.job.follower]}
        lap_one = "nlgl" if "nlgl" in by_f else next(iter(by_f), None)
        if lap_one:
            o = by_f[lap_one]
            i0, i1 = rows[lap_one]["window"]
            figures.append(plots.steady_lap(out / "fig07_steady_lap_3d.png", HELIX, lap_one,
                                            o.track.position[i0:i1], o.track.gamma[i0:i1], o.track.distance[i0:i1]))
        if by_f:
            figures.append(plots.distance_time(
                out / "steady_distance.png", "Distance to the path from hover at the path start",
                [(f, o.t, o.track.distance) for f, o in by_f.items()],
                spans={f: (o.t[rows[f]["window"][0]], o.t[rows[f]["window"][1] - 1]) for f, o in by_f.items()}))
            figures.append(plots.table_comparison(
                out / "table6_comparison.png", "Table 6: ours beside the paper's",
                {f: v["ours"] for f, v in table.items()}, {f: v["paper"] for f, v in table.items()},
                [("lap_time_s", "lap time (s)", False), ("mean_distance_m", "mean distance (m)", True),
                 ("mean_abs_yaw_error_deg", "mean |yaw error| (deg)", False),
                 ("mean_speed_mps", "mean speed (m/s)", False),
                 ("computational_effort", "computational effort (NLGL = 1)", True)]))
        return {"table6": table, "computational_effort": effort, "measured_lap": STEADY_LAPS,
                "duration_s": STEADY_DURATION_S, "figures": [p.name for p in figures if p]}


class TransientCampaign(Campaign):
    needs_steady = True
    quantity = ""  # what the initial condition sweeps
    unit = ""
    paper_figure_values: tuple = ()  # the initial conditions of the paper's 3-D figures ...
    figure_numbers: tuple = ()  # ... and their numbers
    indicator_figure = ""

    def __init__(self, values: list[float] | None = None, duration_s: float = TRANSIENT_DURATION_S):
        self.values = list(values) if values is not None else self.paper_values()
        self.duration_s = float(duration_s)

    def paper_values(self) -> list[float]:
        raise NotImplementedError

    def initial_conditions(self) -> list[float]:
        return self.values

    def figure_values(self) -> tuple:
        """The paper's 3-D figures' initial conditions, or the sweep's ends when it lacks them."""
        if all(v in self.values for v in self.paper_figure_values):
            return self.paper_figure_values
        return (self.values[0], self.values[-1]) if len(self.values) > 1 else tuple(self.values)

    def start(self, follower: str, value: float) -> tuple[tuple[float, float, float], float]:
        """(position, yaw deg), paper frame."""
        raise NotImplementedError

    def label(self, value: float) -> str:
        return f"{self.quantity} = {value:g} {self.unit}"

    def jobs(self, ctx, out):
        jobs = []
        for value in self.initial_conditions():
            for f in ctx.followers:
                position, yaw = self.start(f, value)
                tag = f"{self.name}-{f}-{value:g}"
                condition = f"{self.label(value)}, yaw {yaw:.1f}°" if yaw != value else self.label(value)
                jobs.append(Job(self.name, f, condition, value, hover_spec(tag, f, position, yaw, self.duration_s),
                                out / "runs" / tag))
        return jobs

    def indicators(self, outcome: RunOutcome, d_ss: float | None) -> TransientIndicators | None:
        if not outcome.ok or d_ss is None:
            return None
        tr = outcome.track
        return transient_indicators(outcome.t, tr.distance, tr.gamma, tr.commands, d_ss)

    def key_figure(self, ctx, outcome):
        if not outcome.ok:
            return "FAILED " + str(outcome.failure)[:60]
        ind = self.indicators(outcome, ctx.steady_distance().get(outcome.job.follower))
        if ind is None:
            return "no d_ss"
        return f"t_conv {ind.t_conv_s:.2f} s" if ind.converged else f"not converged in {self.duration_s:g} s"

    def analyse(self, ctx, out, outcomes, runs):
        from tools import plots

        d_own = ctx.steady_distance()
        d_paper = {f: PAPER_TABLE6[f]["mean_distance_m"] for f in PAPER_TABLE6}
        table: dict[str, dict] = {}
        for run, o in zip(runs, outcomes):
            own = self.indicators(o, d_own.get(o.job.follower))
            paper = self.indicators(o, d_paper.get(o.job.follower))
            run["start_yaw_paper_deg"] = -o.job.spec.yaw_deg
            run["indicators"] = own.as_dict() if own else None
            run["indicators_paper_d_ss"] = paper.as_dict() if paper else None
            if o.ok:
                run["c_eff_split_pct_per_s"] = effort_split(o, own)
                run["final_distance_m"] = float(o.track.distance[-1])
                run["max_abs_yaw_error_last_10s_deg"] = float(np.degrees(np.max(np.abs(
                    o.track.yaw_error[o.t >= o.t[-1] - 10.0]))))
            entry = table.setdefault(o.job.follower, {"values": [], "own_d_ss": [], "paper_d_ss": []})
            entry["values"].append(o.job.value)
            entry["own_d_ss"].append(run["indicators"])
            entry["paper_d_ss"].append(run["indicators_paper_d_ss"])
        figures = [
            plots.indicator_panels(out / f"{self.indicator_figure}_indicators.png",
                                   f"{self.title}: indicators of eqs. (47)-(50), d_ss from our steady campaign",
                                   f"initial {self.quantity} ({self.unit})",
                                   {f: (v["values"], v["own_d_ss"]) for f, v in table.items()}),
            plots.indicator_panels(out / f"{self.indicator_figure}_indicators_paper_dss.png",
                                   f"{self.title}: the same with the paper's d_ss (Table 6)",
                                   f"initial {self.quantity} ({self.unit})",
                                   {f: (v["values"], v["paper_d_ss"]) for f, v in table.items()}),
        ]
        for value, number in zip(self.figure_values(), self.figure_numbers):
            chosen = [(o, run) for o, run in zip(outcomes, runs) if o.ok and o.job.value == value]
            if not chosen:
                continue
            trajectories = [plots.Trajectory(o.job.follower, o.track.position,
                                             _conv_index(o, run["indicators"])) for o, run in chosen]
            figures.append(plots.trajectory_3d(
                out / f"fig{number:02d}_{self.name}_{value:g}_3d.png",
                f"Fig. {number}: {self.label(value)} — circles: convergence (eq. 47); solid before, dotted after",
                HELIX, trajectories))
            figures.append(plots.distance_time(
                out / f"{self.name}_{value:g}_distance.png",
                f"Distance to the path, {self.label(value)}; dashed: 10 d_ss (eq. 47)",
                [(o.job.follower, o.t, o.track.distance) for o, _ in chosen],
                thresholds={o.job.follower: run["indicators"]["threshold_m"] for o, run in chosen
                            if run["indicators"]}))
        return {"table": table, "d_ss_own_m": d_own, "d_ss_paper_m": {f: d_paper[f] for f in ctx.followers},
                "duration_s": self.duration_s, "convergence_factor": CONVERGENCE_FACTOR,
                "min_converged_tail_s": MIN_CONVERGED_TAIL_S,
                "c_eff_window": "[t_init, t_conv] (the convergence period, as Fig. 8); c_eff_run_pct_per_s: whole run",
                "figures": [p.name for p in figures if p]}


def effort_split(outcome: RunOutcome, indicators: TransientIndicators | None) -> dict:
    """Eq. (49) over the first ``START_KICK_S`` and over the rest of the convergence period."""
    t, u = outcome.t, outcome.track.commands
    k_kick = int(np.searchsorted(t, START_KICK_S))
    out = {"first_s": control_effort(t, u, 0, k_kick)}
    if indicators and indicators.converged:
        k = int(np.searchsorted(t, indicators.t_conv_s - 1e-9))
        out["rest_of_convergence"] = control_effort(t, u, k_kick, k) if k > k_kick else None
    return out


def _conv_index(outcome: RunOutcome, indicators: dict | None) -> int | None:
    if not indicators or not indicators["converged"]:
        return None
    return int(np.searchsorted(outcome.t, indicators["t_conv_s"] - 1e-9))


class TransientXCampaign(TransientCampaign):
    name = "transient-x"
    title = "Transient regime, initial x"
    quantity, unit = "x0", "m"
    paper_figure_values, figure_numbers = FIGURE_X0_M, (9, 10)
    indicator_figure = "fig08"

    def paper_values(self):
        return [TRANSIENT_X0_STEP_M * k for k in range(1, TRANSIENT_X0_COUNT + 1)]

    def start(self, follower, value):
        position = (value, 0.0, PATH_START[2])
        return position, transient_start_yaw_deg(follower, position)


class TransientYawCampaign(TransientCampaign):
    name = "transient-yaw"
    title = "Transient regime, initial yaw"
    quantity, unit = "yaw0", "deg"
    paper_figure_values, figure_numbers = FIGURE_YAW_DEG, (12, 13)
    indicator_figure = "fig11"

    def paper_values(self):
        steps = round(TRANSIENT_YAW_MAX_DEG / TRANSIENT_YAW_STEP_DEG)
        return [TRANSIENT_YAW_STEP_DEG * k for k in range(steps + 1)]

    def start(self, follower, value):
        return PATH_START, value


class WindCampaign(Campaign):
    name = "wind"
    title = f"Time-varying wind, {WIND_DURATION_S:g} s (§5.4, Table 7, Fig. 14)"

    def jobs(self, ctx, out):
        return [Job(self.name, f, f"wind seed {WIND_SEED}", None,
                    hover_spec(f"wind-{f}", f, PATH_START, TANGENT_YAW_DEG, WIND_DURATION_S, wind=WIND_MODEL),
                    out / "runs" / f) for f in ctx.followers]

    def key_figure(self, ctx, outcome):
        if not outcome.ok:
            return "FAILED " + str(outcome.failure)[:60]
        tr = outcome.track
        return f"d {np.mean(tr.distance):.3f} m, γ {tr.gamma[-1] - tr.gamma[0]:.2f}"

    def analyse(self, ctx, out, outcomes, runs):
        from tools import plots

        table = {}
        anywhere: dict[str, np.ndarray] = {}
        for run, o in zip(runs, outcomes):
            if not o.ok:
                table[o.job.follower] = {"ours": {"failure": o.failure}, "paper": PAPER_TABLE7.get(o.job.follower)}
                continue
            seg = o.track.segment(0, len(o.track))
            ours = {k: seg[k] for k in ("mean_distance_m", "mean_abs_yaw_error_deg", "mean_speed_mps",
                                        "gamma_travelled", "max_distance_m", "mean_yaw_error_deg", "control_effort")}
            anywhere_d, anywhere_yaw = nearest_anywhere(o.track)
            if np.max(np.abs(anywhere_d - o.track.distance)) > ANYWHERE_DIFFERS_M:
                anywhere[o.job.follower] = anywhere_d
            ours["mean_distance_anywhere_m"] = float(np.mean(anywhere_d))
            ours["mean_abs_yaw_error_anywhere_deg"] = float(np.degrees(np.mean(np.abs(anywhere_yaw))))
            ours["gamma_stalled_s"] = float(np.sum(np.diff(o.t)[np.diff(o.track.gamma) <= 0.0]))
            ours.update(wind_sensitivity(o))
            run["wind_metrics"] = ours
            table[o.job.follower] = {"ours": ours, "paper": PAPER_TABLE7.get(o.job.follower)}
        figures = []
        ok = [o for o in outcomes if o.ok]
        if ok:
            figures.append(plots.wind_figure(out / "fig14_wind.png", ok[0].t, ok[0].wind_force_ne,
                                             [(o.job.follower, o.t, o.track.distance) for o in ok], WIND_SEED,
                                             [(o.job.follower, o.t, anywhere[o.job.follower]) for o in ok
                                              if o.job.follower in anywhere]))
            figures.append(plots.trajectory_3d(out / "wind_trajectories_3d.png",
                                               f"{WIND_DURATION_S:g} s in the paper's wind (seed {WIND_SEED})",
                                               HELIX, [plots.Trajectory(o.job.follower, o.track.position, None)
                                                       for o in ok], gamma_end=max(o.track.gamma[-1] for o in ok),
                                               convergence=False))
            figures.append(plots.table_comparison(
                out / "table7_comparison.png", "Table 7: ours beside the paper's",
                {f: v["ours"] for f, v in table.items()}, {f: v["paper"] for f, v in table.items()},
                [("mean_distance_m", "mean distance (m)", True),
                 ("mean_abs_yaw_error_deg", "mean |yaw error| (deg)", False),
                 ("mean_speed_mps", "mean speed (m/s)", False), ("gamma_travelled", "path travelled γ (rad)", False),
                 ("mean_distance_anywhere_m", "mean distance to the whole path (m; paper: its mean distance)", True,
                  "mean_distance_m")]))
        wind = ok[0].wind_force_ne if ok else None
        wind_summary = None
        if wind is not None:
            magnitude = np.hypot(wind[:, 0], wind[:, 1])
            wind_summary = {"mean_force_n": float(np.mean(magnitude)), "max_force_n": float(np.max(magnitude)),
                            "mean_heading_deg": float(np.degrees(np.mean(np.arctan2(wind[:, 1], wind[:, 0]))))}
        return {"table7": table, "seed": WIND_SEED, "duration_s": WIND_DURATION_S, "wind": wind_summary,
                "fl_static_response": fl_static_response(), "figures": [p.name for p in figures if p]}


def evidence_row(outcome: RunOutcome) -> dict:
    """``steady_row``; for a run that flew, but not two laps (a loop that oscillates instead of settling),
    the same metrics over the second half of the run, flagged ``unstable``."""
    row = steady_row(outcome)
    if "failure" not in row or not outcome.ok:
        return row
    tr = outcome.track
    half = len(tr) // 2
    row = tr.segment(half, len(tr))
    row["mean_radial_offset_m"] = float(np.mean(np.hypot(tr.position[half:, 0], tr.position[half:, 1]) - HELIX_RADIUS_M))
    row.update(unstable=True, laps_completed=len(tr.laps(tr.path.lap_gamma, STEADY_LAPS)), lap_time_s=None)
    return row


def drag_airframe(out: Path, drag: float) -> Path:
    """A copy of the default airframe file with a linear body drag on each axis (paper-errata item 14)."""
    text = airframe_path(DEFAULT_AIRFRAME).read_text()
    text, n_drag = re.subn(r"^linear_body_n_per_mps\s*=.*$", f"linear_body_n_per_mps = [{drag}, {drag}, {drag}]",
                           text, count=1, flags=re.MULTILINE)
    text, n_name = re.subn(r'^name\s*=.*$', f'name = "{DEFAULT_AIRFRAME}-drag-{drag:g}"', text, count=1, flags=re.MULTILINE)
    if n_drag != 1 or n_name != 1:
        raise RuntimeError(f"cannot find the drag and name lines of the {DEFAULT_AIRFRAME} airframe file")
    path = out / "airframes" / f"{DEFAULT_AIRFRAME}-drag-{drag:g}.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    if load_airframe(path).linear_drag != (drag, drag, drag):
        raise RuntimeError(f"{path}: the drag did not take")
    return path


class EvidenceCampaign(Campaign):
    """Steady-state runs that test the explanations of errata items 3, 7, 11, 14 and 15."""

    name = "evidence"
    title = "Evidence: drag, printed misprints, L/δ sweep (steady state, second lap)"
    needs_steady = True

    def jobs(self, ctx, out):
        drag = str(drag_airframe(out, DRAG_N_PER_MPS))
        jobs = []

        def add(group, f, condition, value=None, params=None, airframe=DEFAULT_AIRFRAME):
            tag = f"{group}-{f}" + (f"-{value:g}" if value is not None else "")
            jobs.append(Job(self.name, f, condition, value,
                            hover_spec(tag, f, PATH_START, TANGENT_YAW_DEG, STEADY_DURATION_S, params),
                            out / "runs" / tag, airframe, group))

        for f in ctx.followers:
            add("drag", f, f"drag {DRAG_N_PER_MPS:g} N/(m/s)", airframe=drag)
        for f, params in PRINTED_VARIANTS.items():
            if f in ctx.followers:
                label = ", ".join(f"{k}={v}" for k, v in params.items())
                add("printed", f, label, params=params)
                add("printed-drag", f, label + " + drag", params=params, airframe=drag)
        for f, key in LOOKAHEAD_PARAM.items():
            if f in ctx.followers:
                for value in LOOKAHEAD_SWEEP_M:
                    add("lookahead", f, f"{key} = {value:g} m", value, {key: value})
        return jobs

    def key_figure(self, ctx, outcome):
        row = evidence_row(outcome)
        if row.get("unstable"):
            return f"{row['laps_completed']} lap(s) only, d {row['mean_distance_m']:.2g} m"
        return SteadyCampaign.key_figure(self, ctx, outcome)

    def analyse(self, ctx, out, outcomes, runs):
        from tools import plots

        baseline = {f: v["ours"] for f, v in ctx.results.get("steady", {}).get("table6", {}).items()}
        keys = ("lap_time_s", "mean_distance_m", "mean_abs_yaw_error_deg", "mean_yaw_error_deg", "mean_speed_mps",
                "max_distance_m", "mean_radial_offset_m")
        groups: dict[str, dict] = {}
        for run, o in zip(runs, outcomes):
            row = evidence_row(o)
            run["steady"] = row
            summary = {k: row.get(k) for k in keys + ("unstable", "laps_completed")} if "failure" not in row \
                else {"failure": row["failure"]}
            if o.job.group == "lookahead":
                groups.setdefault("lookahead", {}).setdefault(o.job.follower, {})[f"{o.job.value:g}"] = summary
            else:
                groups.setdefault(o.job.group, {})[o.job.follower] = summary
        sweep = groups.get("lookahead", {})
        for f, key in LOOKAHEAD_PARAM.items():
            if f in sweep and f in baseline:  # Table 4's value is the steady campaign's run
                table4 = follower_params(f)[key]
                sweep[f][f"{table4:g}"] = {k: baseline[f].get(k) for k in keys}
                sweep[f] = dict(sorted(sweep[f].items(), key=lambda kv: float(kv[0])))
        figures = []
        if "drag" in groups:
            figures.append(plots.drag_evidence(out / "evidence_drag.png", baseline, groups["drag"],
                                               PAPER_TABLE6, DRAG_N_PER_MPS, groups.get("printed-drag")))
        if sweep:
            figures.append(plots.lookahead_sweep(out / "evidence_lookahead.png", sweep, PAPER_TABLE6,
                                                 {f: follower_params(f)[k] for f, k in LOOKAHEAD_PARAM.items()}))
        return {"drag_n_per_mps": DRAG_N_PER_MPS, "groups": groups, "baseline": baseline,
                "printed_variants": PRINTED_VARIANTS, "figures": [p.name for p in figures if p]}


CAMPAIGNS: dict[str, Campaign] = {c.name: c for c in (SteadyCampaign(), TransientXCampaign(),
                                                       TransientYawCampaign(), WindCampaign(), EvidenceCampaign())}


# --- the command ------------------------------------------------------------------------------------
def load_results(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def plan(names: list[str], out: Path, followers: list[str], campaigns: dict[str, Campaign],
         d_ss_given: bool = False) -> tuple[list[str], dict]:
    """The campaigns to fly, steady first when another needs its d_ss and DIR has none for every
    follower, and the earlier results of DIR that are reused."""
    reused = {}
    if any(campaigns[n].needs_steady for n in names) and "steady" not in names and not d_ss_given:
        steady = load_results(out / "steady" / "results.json")
        have = set((steady or {}).get("table6", {}))
        if steady and set(followers) <= have:
            reused["steady"] = steady
            log.info("reusing %s for d_ss", out / "steady" / "results.json")
        else:
            names = ["steady", *names]
    return [n for n in CAMPAIGN_ORDER if n in names], reused


def run_campaigns(names: list[str], out: Path, followers: list[str], jobs: int, log_level: str = "WARNING",
                  campaigns: dict[str, Campaign] | None = None, d_ss: dict[str, float] | None = None) -> dict:
    """Fly ``names`` into ``out``; write DIR/results.json and DIR/report.md; return the results.

    ``campaigns`` replaces some of the paper's campaign definitions (e.g. a shorter sweep); ``d_ss``
    gives eq. (47)'s steady-state distances instead of flying the steady campaign."""
    from tools.report import write_report

    campaigns = {**CAMPAIGNS, **(campaigns or {})}

    unknown = [f for f in followers if f not in FOLLOWERS]
    if unknown:
        raise ValueError(f"unknown followers {unknown} (known: {', '.join(FOLLOWERS)})")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names, reused = plan(names, out, followers, campaigns, d_ss is not None)
    t0 = time.perf_counter()
    with StackPool(out / "stacks", jobs, log_level) as pool:
        ctx = Context(out, list(followers), pool, dict(reused), d_ss)
        for name in names:
            ctx.results[name] = campaigns[name].run(ctx)
    wall = time.perf_counter() - t0
    everything = {}
    for name in CAMPAIGN_ORDER:  # whatever DIR holds, this invocation's results taking precedence
        found = ctx.results.get(name) or load_results(out / name / "results.json")
        if found:
            everything[name] = found
    summary = {"campaigns": everything, "flown": names, "reused": sorted(reused), "jobs": jobs,
               "wall_time_s": wall, "followers": list(followers)}
    (out / "results.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    write_report(out, summary)
    return summary


def run_campaign(args) -> int:
    """``quadpath experiment CAMPAIGN --out DIR [--followers ...] [--jobs N]``."""
    names = list(CAMPAIGN_ORDER) if args.campaign == "all" else [args.campaign]
    summary = run_campaigns(names, args.out, args.followers, args.jobs, getattr(args, "log_level", "WARNING"))
    if not getattr(args, "keep_truth", False):
        drop_truth_logs(Path(args.out), names)
    print_tables(summary)
    failed = [r for c in summary["flown"] for r in summary["campaigns"][c].get("failed_runs", [])]
    print(f"quadpath experiment {args.campaign}: {len(summary['flown'])} campaign(s), "
          f"{summary['wall_time_s']:.0f} s wall with {args.jobs} stack(s); report: {Path(args.out) / 'report.md'}"
          + (f"; FAILED runs: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


def drop_truth_logs(out: Path, names: list[str]) -> None:
    """The truth logs (3.5 MB a run) were read into the CSV series, results and report; a campaign
    keeps them only when asked (``--keep-truth``): ``all`` would otherwise leave some 400 MB."""
    for name in names:
        for log_file in (out / name / "runs").glob("*/truth.bin"):
            log_file.unlink()


def _cell(v, spec: str) -> str:
    return format(v, spec) if isinstance(v, (int, float)) and v is not None and math.isfinite(v) else "-"


def print_tables(summary: dict) -> None:
    c = summary["campaigns"]
    if "steady" in c and "steady" in summary["flown"]:
        print("Table 6 (ours / paper)")
        print(f"{'':24} {'lap s':>15} {'mean d m':>19} {'|e_psi| deg':>13} {'speed m/s':>13} {'effort':>13}")
        for f, v in c["steady"]["table6"].items():
            o, p = v["ours"], v["paper"] or {}
            print(f"{f:24} {_cell(o.get('lap_time_s'), '7.2f')}/{_cell(p.get('lap_time_s'), '<7.2f')} "
                  f"{_cell(o.get('mean_distance_m'), '9.2e')}/{_cell(p.get('mean_distance_m'), '<9.4f')} "
                  f"{_cell(o.get('mean_abs_yaw_error_deg'), '6.2f')}/{_cell(p.get('mean_abs_yaw_error_deg'), '<6.2f')} "
                  f"{_cell(o.get('mean_speed_mps'), '6.3f')}/{_cell(p.get('mean_speed_mps'), '<6.3f')} "
                  f"{_cell(o.get('computational_effort'), '6.2f')}/{_cell(p.get('computational_effort'), '<6.2f')}")
    if "wind" in c and "wind" in summary["flown"]:
        print("Table 7 (ours / paper)")
        print(f"{'':24} {'mean d m':>15} {'|e_psi| deg':>15} {'speed m/s':>13} {'gamma':>15}")
        for f, v in c["wind"]["table7"].items():
            o, p = v["ours"], v["paper"] or {}
            print(f"{f:24} {_cell(o.get('mean_distance_m'), '7.4f')}/{_cell(p.get('mean_distance_m'), '<7.4f')} "
                  f"{_cell(o.get('mean_abs_yaw_error_deg'), '7.2f')}/{_cell(p.get('mean_abs_yaw_error_deg'), '<7.2f')} "
                  f"{_cell(o.get('mean_speed_mps'), '6.3f')}/{_cell(p.get('mean_speed_mps'), '<6.3f')} "
                  f"{_cell(o.get('gamma_travelled'), '7.2f')}/{_cell(p.get('gamma_travelled'), '<7.2f')}")
    for name in ("transient-x", "transient-yaw"):
        if name in c and name in summary["flown"]:
            print(f"{name}: t_conv s (d_ss ours), per initial condition")
            for f, v in c[name]["table"].items():
                cells = [_cell(i["t_conv_s"], '5.1f') if i else "-" for i in v["own_d_ss"]]
                print(f"  {f:24} " + " ".join(f"{x:>5}" for x in cells))
