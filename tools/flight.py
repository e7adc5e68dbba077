"""One flight of the whole stack: start the three programs, fly, stop them, compute the metrics."""

from __future__ import annotations

import contextlib
import json
import logging
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from guidance.flight_plan import FINISH_HOVER, FINISH_LAND, FINISHES, START_GROUND, START_HOVER, STARTS, Tolerances
from guidance.paths import Path as CoursePath
from guidance.registry import MISSION, build_path
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME
from quadpath_interfaces.bus import guidance_status_key, open_session
from quadpath_interfaces.fleet import DEFAULT_SPACING_M, row_bearing, vehicle_file, vehicle_names
from quadpath_interfaces.frames import flip, flip_yaw, flip_z
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import SPIN_US
from quadpath_interfaces.signing import load_key_file
from sitl.sensor_profile import load_sensor_profile
from sitl.wind import make_wind
from tools.launch import Stack, StackPorts, pace_arguments
from tools.metrics import fleet_metrics, flight_metrics
from tools.mission_file import load_mission, upload_mission
from tools.recording import API_TLOG

log = logging.getLogger(__name__)

#: ``--estimator`` -> the autopilot's QP_EST (autopilot.estimator)
ESTIMATORS = ("truth", "ekf")
GUIDANCE_GRACE_S = 15.0  # wall s the guidance may take to exit once the simulator has ended
#: the guidance's settle before the path (distance m, speed m/s) in a velocity wind (constant, dryden):
#: the loiter holds a steady offset in a mean wind and turbulence keeps the vehicle moving (dryden:5
#: at 3 m, measured: 0.28 m off, 0.1 m/s mean speed), so the calm-air 5 cm / 5 cm/s is never met
SETTLE_IN_WIND = (0.5, 0.5)
#: ... and on the EKF in calm air: at rest a horizontal accelerometer bias b is indistinguishable
#: from a tilt (the EKF's attitude takes it, b/g), and Table 3's velocity loop has no integrator, so
#: the hold sits b/(g·QP_VEL_KP·QP_POS_KP) off (6.4 cm at px4-sitl's σ 0.196 m/s²) until the path's
#: turning makes the bias observable; the GPS's own 2.6 cm wander keeps it moving
SETTLE_ON_EKF = (0.2, 0.1)


def settle_tolerances(wind: str, estimator: str) -> Tolerances:
    """How still the vehicle must hold at the path's start before the follower takes over, for a
    flight in ``wind`` on ``estimator``: the calm-air defaults, or SETTLE_IN_WIND / SETTLE_ON_EKF
    where those can never be met.  The guidance program gets them as --settle-distance-m and
    --settle-speed-mps; a ``LockstepClient.fly`` as ``tolerances=``."""
    if make_wind(wind).kind == "velocity":
        distance, speed = SETTLE_IN_WIND
    elif estimator != "truth":
        distance, speed = SETTLE_ON_EKF
    else:
        return Tolerances()
    return Tolerances(settle_distance_m=distance, settle_speed_mps=speed)


def check_ends(start: str, finish: str, estimator: str) -> None:
    """A start and a finish the stack can fly.  From a hover only on ground truth: the EKF has no position until
    its first GPS fix (0.1–0.5 s), and a vehicle held on that garbage lurches (measured: 25° of pitch,
    1.1 m/s sideways); a ground start lets it converge before arming, as PX4's pre-arm checks do."""
    if start not in STARTS:
        raise ValueError(f"a flight starts from one of {', '.join(STARTS)}, not {start!r}")
    if finish not in FINISHES:
        raise ValueError(f"a flight finishes with one of {', '.join(FINISHES)}, not {finish!r}")
    if start == START_HOVER and estimator != "truth":
        raise ValueError("a hover start flies on ground truth: the EKF needs the ground start to converge")


@dataclass
class FlightConfig:
    follower: str = "nlgl"  # a registered name or module:Class
    path: str = "helix"  # a registered name, module:callable or "mission"
    laps: float = 2.0
    start: str = START_GROUND  # on the ground below the path start, or hovering at it (guidance.flight_plan)
    finish: str = FINISH_LAND  # land and disarm after the laps, or end the run there, hovering
    wind: str = "none"
    seed: int = 0  # the wind's and the sensors' noise
    sensors: str = "ideal"  # a sensor profile: built-in name or .toml file (sitl.sensor_profile)
    lockstep: bool = True
    speed: float = 1.0  # real-time speed factor (real-time mode only)
    max_speed: float | None = None  # lockstep no faster than this × real time (None: as fast as it goes)
    latency_ms: float = 0.0  # lockstep link latency (QP_LINK_LAT_MS)
    airframe: str = DEFAULT_AIRFRAME
    rate_hz: float | None = None
    follower_params: str | None = None  # a follower parameter file (TOML)
    follower_set: dict = field(default_factory=dict)  # follower parameter / variant overrides
    path_set: dict = field(default_factory=dict)  # path parameters
    gcs_streams: bool = True
    spin_us: float = SPIN_US  # lockstep waits poll this long before sleeping (sitl, autopilot)
    mission: str | None = None  # mission file, uploaded over the GCS link before the guidance starts
    max_sim_time_s: float | None = None  # default: from the course's length
    wall_timeout_s: float | None = None
    follower_timeout_s: float = 1.0  # wall s a follower call may take before it counts as hung
    battery_charge: float = 1.0  # the pack's charge at start, 0..1
    answer_delay_ms: float = 0.0  # the guidance waits this long (wall) before each answer: a test of lockstep
    signing_key: str | None = None  # a MAVLink 2 signing key file: the autopilot, guidance and mission upload sign
    estimator: str = "truth"  # the autopilot's QP_EST: "truth" (0) or "ekf" (1), logged to estimate.bin
    vehicles: int = 1  # in one world on one clock, each its own autopilot and guidance (quadpath_interfaces.fleet)
    vehicle_names: list[str] | None = None  # default: quad alone, quad0..quad{N-1} for several
    spacing_m: float = DEFAULT_SPACING_M  # between neighbours' origins, in a row to the right of the path start

    def course(self) -> CoursePath | None:
        """The course the guidance will fly (None for a mission: it is downloaded in flight)."""
        if self.path == MISSION:
            return None
        return build_path(self.path, self.path_set).for_laps(self.laps)

    def spawn(self) -> tuple[tuple[float, float, float], float]:
        """Where the vehicle starts: on the ground below the path start or hovering at it, facing along
        the path (NED position, yaw deg).  A mission starts at home, below its path's start
        (guidance.path_choice)."""
        check_ends(self.start, self.finish, self.estimator)
        course = self.course()
        if course is None:
            if self.start == START_HOVER:
                raise ValueError("a mission takes off from home: it cannot start hovering")
            return (0.0, 0.0, 0.0), 0.0
        x, y, z = course.point(course.gamma_start)
        if self.start == START_HOVER and z <= 0.0:
            raise ValueError(f"the path starts at {z:g} m: a hover start needs it above the ground")
        north, east, _ = flip(x, y, 0.0)
        down = flip_z(z) if self.start == START_HOVER else 0.0  # not -0.0: the truth log's header keeps it
        return (north, east, down), math.degrees(flip_yaw(course.heading(course.gamma_start)))

    def names(self) -> list[str]:
        return vehicle_names(self.vehicles, self.vehicle_names)

    def row_bearing_deg(self) -> float:
        """Several vehicles: their origins line up to the right of the path start's heading, so each
        flies the whole course moved sideways by its origin (quadpath_interfaces.fleet)."""
        return math.degrees(row_bearing(math.radians(self.spawn()[1])))


def expected_sim_time(cfg: FlightConfig) -> float:
    """Simulated s a flight should take: take-off and settling, the laps at ~0.45 m/s, landing."""
    course = cfg.course()
    lap_m = 20.0 if course is None else course.arc_length(course.gamma_start, course.gamma_start + course.lap_gamma)
    take_off = 60.0 if cfg.start == START_GROUND else 0.0
    return take_off + cfg.laps * lap_m / 0.45 + (40.0 if cfg.finish == FINISH_LAND else 0.0)


def fly(cfg: FlightConfig, run_dir: Path, progress=None, ports: StackPorts | None = None, monitor=None,
        mcap: Path | None = None, watch_port: int | None = None) -> dict:
    """Fly once; returns the metrics dictionary (also written to run_dir/metrics.json).

    ``monitor(stack)``, if given, makes a watcher of the running stack (``poll()`` a few times a wall
    second, ``close()`` at the end), as ``quadpath bench --soak`` samples the processes' memory.
    ``mcap``: an MCAP file of the flight, written from the run folder once it has landed (the
    statuses kept while it flew; tools.recording).  ``watch_port``: a Foxglove live view of it there."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(asdict(cfg), indent=2))
    mission = load_mission(cfg.mission) if cfg.mission else None  # a bad file fails before anything starts
    signing_key = load_key_file(cfg.signing_key)  # so does a missing key
    signing = [] if cfg.signing_key is None else ["--signing-key", str(Path(cfg.signing_key).resolve())]
    (north, east, down), yaw_deg = cfg.spawn()
    names = cfg.names()
    if len(names) > 1 and (mission is not None or mcap is not None or watch_port is not None):
        raise ValueError("several vehicles fly a path, not a mission, and are not recorded or watched (yet)")
    summary = run_dir / "sitl.json"
    truth, record, ap_summary, estimate, gcs_tlog = (
        [vehicle_file(run_dir / f, n, len(names)) for n in names]
        for f in ("truth.bin", "guidance.json", "autopilot.json", "estimate.bin", "gcs.tlog"))
    for stale in (summary, *truth, *record, *ap_summary, *estimate):
        stale.unlink(missing_ok=True)
    mode = pace_arguments(cfg.lockstep, cfg.speed, cfg.max_speed)
    expected = expected_sim_time(cfg)
    max_sim = cfg.max_sim_time_s or max(900.0, 3.0 * expected)
    paced_s = expected / cfg.max_speed * 2 + 60 if cfg.max_speed is not None else 0.0  # a slow-motion ceiling
    wall_limit = cfg.wall_timeout_s or (max(900.0, 3.0 * expected, paced_s) if cfg.lockstep
                                        else expected / cfg.speed * 2 + 60)
    t0 = time.perf_counter()
    guidance_rcs: list = [None] * len(names)
    casualty_report = None
    with Stack(run_dir, ports, names=names, spacing_m=cfg.spacing_m, row_bearing_deg=cfg.row_bearing_deg()) as stack:
        sitl = stack.start_sitl("--spawn", f"{north},{east},{down}", "--spawn-yaw-deg", str(yaw_deg),
                                "--airframe", cfg.airframe, "--wind", cfg.wind, "--seed", str(cfg.seed),
                                "--sensors", cfg.sensors, *(["--airborne"] if cfg.start == START_HOVER else []),
                                "--truth-log", str(truth[0] if len(names) == 1 else run_dir / "truth.bin"),
                                "--summary", str(summary),
                                "--end-after-disarm", "1.0", "--max-sim-time", str(max_sim),
                                "--spin-us", str(cfg.spin_us), *mode)
        sitl.run_ends = frozenset({0})  # it ends the run by itself after the disarm or at its time limit
        ap_args = ["--airframe", cfg.airframe, "--param", f"QP_LINK_LAT_MS={cfg.latency_ms}", "--spin-us",
                   str(cfg.spin_us)]
        if cfg.lockstep:
            ap_args += ["--lockstep-wait-client", "60"]
        if cfg.finish == FINISH_HOVER:
            ap_args += ["--end-with-client"]  # the simulator ends the run at the guidance's last answer
        if not cfg.gcs_streams:
            ap_args += ["--gcs-streams", "heartbeat"]
        if cfg.battery_charge != 1.0:
            ap_args += ["--battery-charge", str(cfg.battery_charge)]
        if mcap is not None:  # the recording's API link: what the guidance asked and was told, frame by frame
            ap_args += ["--tlog-api", str(run_dir / API_TLOG)]
        ap_args += estimate_params(cfg.estimator, cfg.sensors)
        for i in range(len(names)):
            own = ["--tlog", str(gcs_tlog[i]), "--summary", str(ap_summary[i])]
            if cfg.estimator != "truth":
                own += ["--estimate-log", str(estimate[i])]
            stack.start_autopilot(*ap_args, *own, *signing, index=i)
        if mission is not None:
            upload_mission(mission.items(Home()), stack.ports.gcs_remote, signing_key=signing_key)
        g_args = [*signing, "--follower", cfg.follower, "--path", cfg.path, "--laps", str(cfg.laps),
                  "--start", cfg.start, "--finish", cfg.finish, "--airframe", cfg.airframe,
                  "--max-sim-time", str(max_sim),
                  "--follower-timeout", str(cfg.follower_timeout_s), "--answer-delay-ms", str(cfg.answer_delay_ms)]
        g_args += [] if cfg.lockstep else ["--realtime"]
        settle = settle_tolerances(cfg.wind, cfg.estimator)
        g_args += ["--settle-distance-m", str(settle.settle_distance_m), "--settle-speed-mps",
                   str(settle.settle_speed_mps)]
        if cfg.rate_hz:
            g_args += ["--rate-hz", str(cfg.rate_hz)]
        if cfg.follower_params:
            g_args += ["--params", str(cfg.follower_params)]
        for key, value in cfg.follower_set.items():
            g_args += ["--set", f"{key}={_text(value)}"]
        for key, value in cfg.path_set.items():
            g_args += ["--path-set", f"{key}={_text(value)}"]
        guidances = [stack.start_guidance(*g_args, "--record", str(record[i]), index=i) for i in range(len(names))]
        for guidance in guidances:
            guidance.run_ends = frozenset({0, 1})  # its flight is over: flown (0) or failed and told why (1)
        watchers = ([ProgressWatcher(stack, progress)] if progress else []) + ([monitor(stack)] if monitor else [])
        capture = None
        if mcap is not None:
            from tools.recording.bus_source import StatusCapture  # the recorder's imports, only when asked for

            watchers.append(capture := StatusCapture(stack.ports.zenoh_endpoint, stack.vehicle))
        if watch_port is not None:
            from tools.recording.live_view import LiveViewWatcher

            watchers.append(LiveViewWatcher(watch_port, stack.ports.zenoh_endpoint, stack.vehicle, cfg.course()))
        try:
            while any(g.running() for g in guidances):
                if (dead := stack.casualty()) is not None:
                    casualty_report = stack.stop_after_casualty(dead)
                    break
                if time.perf_counter() - t0 > wall_limit:
                    log.error("flight exceeded %.0f s of wall time; stopping", wall_limit)
                    break
                if not sitl.running():
                    # the simulator ends the run 1 s (simulated) after the disarm, which a guidance that
                    # watched a failsafe land may see only just before: give it the time to exit
                    grace_end = time.perf_counter() + GUIDANCE_GRACE_S
                    if any(g.wait(max(grace_end - time.perf_counter(), 0.0)) is None for g in guidances):
                        log.error("the simulator ended the run; the guidance did not")
                    break
                for watcher in watchers:
                    watcher.poll()
                next((g for g in guidances if g.running()), guidances[0]).wait(0.2)
            if casualty_report is None and (dead := stack.casualty()) is not None:  # at the very end
                casualty_report = stack.stop_after_casualty(dead)
            guidance_rcs = [g.wait(0.0) for g in guidances]
            sitl.wait(10.0)  # it ends the log 1 s (simulated) after the disarm
        finally:
            for watcher in watchers:
                watcher.close()
    wall = time.perf_counter() - t0
    per_vehicle = []
    for i in range(len(names)):
        guidance_rc, guidance_log = guidance_rcs[i], run_dir / f"{stack.process_name('guidance', i)}.log"
        if guidance_rc != 0 and casualty_report is None:
            log.error("guidance exited with %s:\n%s", guidance_rc, guidance_log.read_text()[-2000:]
                      if guidance_log.exists() else "")
        if not truth[i].exists() or not record[i].exists():
            metrics = {"follower": cfg.follower, "path": cfg.path, "completed": False, "wall_time_s": wall,
                       "lockstep": cfg.lockstep, "seed": cfg.seed, "failure": "no truth log or flight record"}
        else:
            metrics = flight_metrics(truth[i], record[i], summary, wall, cfg.seed,
                                     extra={"link_latency_ms": cfg.latency_ms, "run_dir": str(run_dir),
                                            "guidance_exit_code": guidance_rc, "estimator": cfg.estimator},
                                     estimate_path=estimate[i] if estimate[i].exists() else None)
        if casualty_report is not None:  # a process of the stack stopped under the flight: it failed, and says how
            metrics.update(completed=False, failure=casualty_report.splitlines()[0], casualty_report=casualty_report)
        per_vehicle.append(metrics)
    metrics = per_vehicle[0] if len(names) == 1 else fleet_metrics(per_vehicle, names, truth, cfg.airframe)
    (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=2))
    truth = truth[0]
    if mcap is not None and truth.exists():
        from tools.recording.run_folder import record_run

        t_record = time.perf_counter()
        counts = record_run(run_dir, mcap, capture.guidance, capture.autopilot)
        log.info("recorded %s: %d messages in %.1f s", mcap, sum(counts.values()), time.perf_counter() - t_record)
    return metrics


class ProgressWatcher:
    """Follows ``quadpath/<vehicle>/guidance/status`` and reports it every few wall seconds."""

    def __init__(self, stack: Stack, report, every_s: float = 2.0):
        self.report = report
        self.every = every_s
        self._last = time.perf_counter()
        self._status: dict = {}
        self._session = open_session(connect=[stack.ports.zenoh_endpoint])
        self._sub = self._session.declare_subscriber(guidance_status_key(stack.vehicle), self._on_status)

    def _on_status(self, sample) -> None:
        try:
            self._status = json.loads(sample.payload.to_bytes())
        except ValueError:
            pass

    def poll(self) -> None:
        now = time.perf_counter()
        if now - self._last >= self.every and self._status:
            self._last = now
            self.report(self._status)

    def close(self) -> None:
        with contextlib.suppress(Exception):  # closing a zenoh session twice or late must not fail a flight
            self._sub.undeclare()
            self._session.close()


def _text(value) -> str:
    """A parameter value as --set text (lists as JSON, so the guidance reads them back exactly)."""
    return json.dumps(value) if isinstance(value, (list, tuple, dict)) else str(value)


def progress_text(status: dict) -> str:
    """A guidance status as one line: simulated time, phase, γ and distance."""
    gamma = status.get("gamma")
    g = f"  γ = {gamma:6.2f}" if isinstance(gamma, (int, float)) else ""
    d = status.get("distance_m")
    dist = f"  d = {d:.3f} m" if isinstance(d, (int, float)) else ""
    return f"  t = {status.get('t', 0):7.1f} s  {status.get('phase', ''):8s}{g}{dist}"


def print_progress(status: dict) -> None:
    print(progress_text(status), file=sys.stderr, flush=True)


def estimate_params(estimator: str, sensors: str) -> list[str]:
    """The autopilot's ``--param`` arguments for an estimator on a sensor profile: QP_EST, and for
    the EKF what it knows of its sensors (``estimator_params``).  Ground truth takes its acceleration
    from the simulator's truth as well when the accelerometer is not exact (QP_EST_ACC 1): the
    accelerometer's bias would otherwise reach the velocity loops' D signal."""
    if estimator != "truth":
        return ["--param", f"QP_EST={ESTIMATORS.index(estimator)}", *estimator_params(sensors)]
    a = load_sensor_profile(sensors).accelerometer
    return ["--param", "QP_EST_ACC=1"] if a.noise_density or a.random_walk or a.turn_on_bias_sigma else []


def estimator_params(sensors: str) -> list[str]:
    """``--param`` arguments that tell the EKF what a PX4 vehicle knows of its own sensors: the
    declination at home (PX4 looks it up in its world magnetic model at the GPS position,
    EKF2_DECL_TYPE; we have no WMM, the profile holds the field the simulator uses) and the
    receiver's delay (EKF2_GPS_DELAY, which a PX4 user sets for the receiver fitted)."""
    profile = load_sensor_profile(sensors)
    north, east, _ = profile.magnetometer.earth_field_ned
    declination = math.degrees(math.atan2(east, north)) if north or east else 0.0
    return ["--param", f"EKF2_MAG_DECL={declination:.6g}", "--param", f"EKF2_GPS_DELAY={profile.gps.delay_s * 1e3:.6g}"]
