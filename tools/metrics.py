"""Metrics of a flight, from the simulator's ground-truth log (DESIGN §8 keys) — never from telemetry.

Distance = minimum distance from the true position to the path; yaw error = vehicle yaw minus the
path tangent heading at the closest point, wrapped to ±180°.  Laps are counted from the moment the
follower took over at the path start: lap k ends when the closest point passes k laps of γ, found
with the same forward-only search the followers use.  Control effort is eq. (49): the mean over the
lap of (Σ|du_mi/dt|)/4, motor commands in %.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path as FilePath

import numpy as np

from guidance.paths import Helix, Path
from guidance.registry import build_course
from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.estimate_log import read_estimate_log
from quadpath_interfaces.flight_record import FlightRecord
from quadpath_interfaces.frames import flip, flip_yaw, wrap_pi
from quadpath_interfaces.truth import TruthLog
from sitl.sensor_profile import DEFAULT_PROFILE, load_sensor_profile
from sitl.separation import SeparationMonitor
from tools.indicators import control_effort

#: the survey's Table 6 (steady state, one lap) and Table 7 (100 s of wind)
PAPER_TABLE6 = {
    "backstepping": {"lap_time_s": 44.6306, "mean_distance_m": 0.0016, "mean_abs_yaw_error_deg": 1.6094,
                     "mean_speed_mps": 0.4451, "computational_effort": 57.3895},
    "feedback-linearisation": {"lap_time_s": 40.7400, "mean_distance_m": 0.0078, "mean_abs_yaw_error_deg": 3.0522,
                               "mean_speed_mps": 0.4874, "computational_effort": 1.4877},
    "nlgl": {"lap_time_s": 40.3800, "mean_distance_m": 0.0198, "mean_abs_yaw_error_deg": 2.6953,
             "mean_speed_mps": 0.4897, "computational_effort": 1.0},
    "carrot": {"lap_time_s": 40.3800, "mean_distance_m": 0.0194, "mean_abs_yaw_error_deg": 2.6949,
               "mean_speed_mps": 0.4897, "computational_effort": 1.0147},
}
PAPER_TABLE7 = {
    "backstepping": {"mean_distance_m": 0.0859, "mean_abs_yaw_error_deg": 2.5096, "mean_speed_mps": 0.3935,
                     "gamma_travelled": 12.3731},
    "feedback-linearisation": {"mean_distance_m": 0.4491, "mean_abs_yaw_error_deg": 0.8709,
                               "mean_speed_mps": 0.1761, "gamma_travelled": 2.7191},
    "nlgl": {"mean_distance_m": 0.1396, "mean_abs_yaw_error_deg": 14.9657, "mean_speed_mps": 0.4381,
             "gamma_travelled": 13.6861},
    "carrot": {"mean_distance_m": 0.1377, "mean_abs_yaw_error_deg": 14.0547, "mean_speed_mps": 0.4385,
               "gamma_travelled": 13.8209},
}


#: m of path the true position may fall short of the last lap's end when the guidance stopped there
#: on the autopilot's estimate (an EKF's error: centimetres); the ground truth estimator reaches it
LAP_END_TOLERANCE_M = 0.05


TRACK_PROGRESS_ROWS = 5000  # samples between two calls of a Track's progress


class Track:
    """The truth log seen against a path, from ``t_start`` on: per sample t, position (paper frame),
    closest γ, distance, yaw error (rad), speed and motor commands."""

    def __init__(self, truth: TruthLog, path: Path, t_start: float, t_end: float | None = None, progress=None):
        """``progress(fraction)``, if given, hears how far the closest-point search is (a long log's
        track takes a while: about 55 µs a sample)."""
        t = truth["t"]
        keep = t >= t_start - 1e-9
        if t_end is not None:
            keep &= t <= t_end + 1e-9
        self.t = t[keep]
        self.position = np.stack(flip(truth["north"][keep], truth["east"][keep], truth["down"][keep]), axis=1)
        yaw = flip_yaw(truth["yaw"][keep])  # paper frame (the frame helpers work on arrays too)
        self.speed = np.linalg.norm(truth.columns("vn", "ve", "vd")[keep], axis=1)
        self.commands = truth.columns("cmd1", "cmd2", "cmd3", "cmd4")[keep]
        n = len(self.t)
        self.gamma = np.empty(n)
        self.distance = np.empty(n)
        heading = np.empty(n)
        g = path.gamma_start
        for i, p in enumerate(self.position):
            if progress is not None and i % TRACK_PROGRESS_ROWS == 0:
                progress(i / n)
            c = path.progress((float(p[0]), float(p[1]), float(p[2])), g)
            g = c.gamma
            self.gamma[i], self.distance[i] = g, c.distance
            heading[i] = path.heading(g)
        self.yaw_error = wrap_pi(yaw - heading)  # works on arrays too
        self.path = path

    def __len__(self) -> int:
        return len(self.t)

    def index_at_gamma(self, gamma: float) -> int | None:
        """First sample whose closest point is at or past ``gamma``."""
        hits = np.nonzero(self.gamma >= gamma - 1e-12)[0]
        return int(hits[0]) if len(hits) else None

    def segment(self, i0: int, i1: int) -> dict:
        """Metrics over samples [i0, i1); sample i1 (or the last one) closes the interval in time."""
        close = min(i1, len(self.t) - 1)
        sl = slice(i0, i1)
        if close - i0 < 1:
            return {}
        return {
            "lap_time_s": float(self.t[close] - self.t[i0]),
            "mean_distance_m": float(np.mean(self.distance[sl])),
            "max_distance_m": float(np.max(self.distance[sl])),
            "mean_abs_yaw_error_deg": float(np.degrees(np.mean(np.abs(self.yaw_error[sl])))),
            "mean_yaw_error_deg": float(np.degrees(np.mean(self.yaw_error[sl]))),
            "mean_speed_mps": float(np.mean(self.speed[sl])),
            "gamma_travelled": float(self.gamma[close] - self.gamma[i0]),
            "control_effort": control_effort(self.t, self.commands, i0, close),  # eq. (49), % per s
        }

    def laps(self, lap_gamma: float, laps: float) -> list[dict]:
        """One entry per lap flown; a fractional last lap ends where the flight was asked to stop.
        ``lap_times`` keeps each lap's (start, end) simulated time."""
        out = []
        self.lap_times: list[tuple[float, float]] = []
        start = 0
        last_lap = math.ceil(laps - 1e-9)
        for k in range(1, last_lap + 1):
            target = self.path.gamma_start + min(k, laps) * lap_gamma
            end = self.index_at_gamma(target)
            if end is None and k == last_lap and len(self.t) and \
                    self.path.arc_length(float(self.gamma[-1]), target) < LAP_END_TOLERANCE_M:
                end = len(self.t) - 1  # the guidance stopped on its estimate, a little short of the truth
            if end is None:
                break
            lap = self.segment(start, end)
            lap["lap"] = k
            out.append(lap)
            self.lap_times.append((float(self.t[start]), float(self.t[min(end, len(self.t) - 1)])))
            start = end
        return out


def read_json(path) -> dict:
    p = FilePath(path)
    return json.loads(p.read_text()) if p.exists() else {}


def ideal_sensors() -> dict:
    """The ``sensors`` entry of a run whose truth log names none: the ideal profile."""
    return load_sensor_profile(DEFAULT_PROFILE).describe()


def estimation_error(truth: TruthLog, estimate: dict[str, np.ndarray], t0: float, t1: float) -> dict:
    """Position RMS (m) and yaw RMS (deg) of the autopilot's estimate against the truth over [t0, t1]:
    the truth interpolated to each estimate row's time (both on the simulator's clock)."""
    t = estimate["t"]
    keep = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if not keep.any():
        return {"estimation_position_rms_m": None, "estimation_yaw_rms_deg": None}
    te = t[keep]
    err2 = np.zeros(len(te))
    for name in ("north", "east", "down"):
        err2 += (estimate[name][keep] - np.interp(te, truth["t"], truth[name])) ** 2
    true_yaw = np.interp(te, truth["t"], np.unwrap(truth["yaw"]))
    yaw_err = wrap_pi(estimate["yaw"][keep] - true_yaw)
    return {"estimation_position_rms_m": float(np.sqrt(np.mean(err2))),
            "estimation_yaw_rms_deg": float(np.degrees(np.sqrt(np.mean(yaw_err ** 2))))}


def flight_metrics(truth_path, record_path, sitl_summary_path=None, wall_time_s: float | None = None,
                   seed: int | None = None, extra: dict | None = None, estimate_path=None) -> dict:
    """The metrics JSON of one `quadpath fly` (contract keys first, then the rest).  With an estimate
    log (the EKF flew), the estimation error over the last lap too."""
    record = FlightRecord.read(record_path)
    summary = read_json(sitl_summary_path) if sitl_summary_path else {}
    truth = TruthLog.read(truth_path)
    laps_wanted = math.ceil((record.laps or 0) - 1e-9)
    laps: list[dict] = []
    lap_times: list[tuple[float, float]] = []
    if record.follow_started is not None:
        path = build_course(record.path_spec)
        track = Track(truth, path, record.follow_started, record.events.get("land"))
        laps = track.laps(record.lap_gamma, record.laps or 0)
        lap_times = track.lap_times
    completed = bool(record.phase == "done" and record.ok and len(laps) == laps_wanted and laps_wanted > 0)
    last = laps[-1] if laps else {}
    compute = record.compute
    out = {
        "follower": record.follower,
        "path": record.path,
        "completed": completed,
        "lap_time_s": last.get("lap_time_s"),
        "mean_distance_m": last.get("mean_distance_m"),
        "max_distance_m": last.get("max_distance_m"),
        "mean_abs_yaw_error_deg": last.get("mean_abs_yaw_error_deg"),
        "mean_speed_mps": last.get("mean_speed_mps"),
        "gamma_travelled": last.get("gamma_travelled"),
        "control_effort": last.get("control_effort"),
        "compute_us_mean": compute.mean_us,
        "sim_time_s": summary.get("sim_time_s", float(truth["t"][-1]) if len(truth) else 0.0),
        "wall_time_s": wall_time_s,
        "realtime_factor": summary.get("realtime_factor"),
        "lockstep": record.lockstep,
        "seed": seed,
        "laps": laps,
        "laps_requested": record.laps,
        "variants": record.variants,
        "follower_params": record.params,
        "follower_rate_hz": record.rate_hz,
        "follower_output": record.follower_output,
        "path_spec": record.path_spec.to_dict(),
        "compute_us": asdict(compute),
        "events_s": record.events,
        "failure": record.failure,
        "wind": truth.header.get("wind"),
        "sensors": truth.header.get("sensors") or ideal_sensors(),  # no entry: flown on ideal sensors
        "airframe": truth.header.get("airframe"),
        "physics_us_per_step": summary.get("physics_us_per_step"),
        "truth_rows": len(truth),
        "paper_table6": PAPER_TABLE6.get(record.follower) if is_paper_helix(record) else None,
    }
    if estimate_path is not None:
        t0, t1 = lap_times[-1] if lap_times else (0.0, float(truth["t"][-1]) if len(truth) else 0.0)
        out.update(estimation_error(truth, read_estimate_log(estimate_path), t0, t1))
    if extra:
        out.update(extra)
    return out


def is_paper_helix(record: FlightRecord) -> bool:
    """The survey's helix (eq. 44), the one its Table 6 was flown on."""
    default = Helix().params
    return record.path_spec.name == "helix" and all(
        math.isclose(record.path_spec.params.get(k, math.nan), v) for k, v in default.items() if k != "turns")


#: what a fleet's metrics JSON says of the whole flight, beside its ``vehicles`` list (one single-vehicle
#: record each)
FLEET_KEYS = ("follower", "path", "sim_time_s", "wall_time_s", "realtime_factor", "lockstep", "seed")


def separation(truth_paths, radii_m) -> dict:
    """The minimum distance between any two vehicles and their contacts (sitl.separation), from their
    truth logs: each row is one HIL step of the one world clock; a row's world position is the log's
    ``fleet.origin_ned`` plus its local position."""
    logs = [TruthLog.read(p) for p in truth_paths]
    names = [log.header.get("fleet", {}).get("vehicle", str(FilePath(p).stem)) for log, p in zip(logs, truth_paths)]
    rows = min(len(log) for log in logs)
    t = logs[0]["t"][:rows]
    for log, name in zip(logs[1:], names[1:]):
        if not np.array_equal(log["t"][:rows], t):
            raise ValueError(f"{name}'s truth log is not on the same clock as {names[0]}'s")
    world = []
    for log in logs:
        origin = log.header.get("fleet", {}).get("origin_ned", (0.0, 0.0, 0.0))
        world.append((log.columns("north", "east", "down")[:rows] + np.asarray(origin)).tolist())
    monitor = SeparationMonitor(names, list(radii_m))
    for k, tk in enumerate(t.tolist()):
        monitor.observe(tk, [w[k] for w in world])
    return monitor.summary()


def fleet_metrics(per_vehicle: list[dict], names: list[str], truth_paths, airframe: str) -> dict:
    """The metrics JSON of ``quadpath fly --vehicles N``: the flight's own keys, ``completed`` when
    every vehicle completed, one single-vehicle record per vehicle under ``vehicles`` (with its
    ``vehicle`` name), and the separation over the flight: ``min_separation_m`` (when, which pair) and
    ``contacts`` (each pair whose arm-length spheres touched: from, until, how close)."""
    first = per_vehicle[0]
    out = {key: first.get(key) for key in FLEET_KEYS}
    out["completed"] = all(m.get("completed") for m in per_vehicle)
    out["vehicle_count"] = len(names)
    present = [p for p in truth_paths if FilePath(p).exists()]
    if len(present) == len(names):
        arm = load_airframe(airframe).arm_length
        out.update(separation(present, [arm] * len(names)))
        out["contact_distance_m"] = 2.0 * arm
    else:
        out.update(min_separation_m=None, contacts=[], failure="a vehicle has no truth log")
    out["vehicles"] = [{"vehicle": name, **m} for name, m in zip(names, per_vehicle)]
    return out
