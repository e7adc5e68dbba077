"""``quadpath``: fly, bring a stack up for other tools, reproduce the paper's experiments, benchmark."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import time
from functools import partial
from pathlib import Path

from guidance.flight_plan import FINISH_LAND, FINISHES, START_GROUND, STARTS
from guidance.followers import FOLLOWERS, FollowerError
from guidance.parameters import ParameterError, parse_assignment, read_params_file
from guidance.registry import MISSION, follower_class
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, load_airframe
from quadpath_interfaces.fleet import DEFAULT_SPACING_M, check_spacing, system_id, vehicle_file, vehicle_names
from quadpath_interfaces.signing import SigningKey, load_key_file, write_key
from sitl.sensor_profile import load_sensor_profile
from sitl.wind import WIND_SPELLINGS, check_wind_spec
from tools.flight import ESTIMATORS, FlightConfig, estimate_params, fly, progress_text
from tools.formatting import number
from tools.launch import Stack, StackPorts, pace_arguments
from tools.loop_response import DEFAULT_AMPLITUDE_M, DEFAULT_OMEGAS
from tools.mission_file import load_mission
from tools.progress import Progress, Rate, clock
from tools.recording import FLIGHT_MCAP, LIVE_VIEW_PORT
from tools.recording.commands import Attachments, add_attach_arguments

SENSORS_HELP = "sensor profile: ideal, px4-sitl or a .toml file (README: Sensor profiles)"

log = logging.getLogger("quadpath")


#: ``quadpath up``'s sensors and estimator: what a PX4 user expects of SITL (issue 11) — PX4 SITL's
#: sensor noise and the onboard EKF.  ``fly`` and the paper's experiments stay ideal + truth.
UP_SENSORS = "px4-sitl"
UP_ESTIMATOR = "ekf"


class Parser(argparse.ArgumentParser):
    """CLI misuse gets one clear line and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def wind_spec(text: str) -> str:
    try:
        return check_wind_spec(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def key_value(text: str) -> tuple[str, str]:
    try:
        return parse_assignment(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_fleet_arguments(parser, how: str) -> None:
    """``--vehicles N``, ``--vehicle-names``, ``--spacing`` (quadpath_interfaces.fleet)."""
    parser.add_argument("--vehicles", type=int, default=1, metavar="N",
                        help=f"vehicles in one world on one simulated clock (default 1): {how}")
    parser.add_argument("--vehicle-names", type=lambda t: t.split(","), metavar="A,B,...",
                        help="their zenoh names (default quad alone, quad0..quad{N-1} for several)")
    parser.add_argument("--spacing", type=float, default=DEFAULT_SPACING_M, metavar="M",
                        help=f"m between neighbours' origins (default {DEFAULT_SPACING_M:g}, PX4's Gazebo row)")


def check_fleet(args, airframe: str) -> list[str]:
    """The vehicles' names, after checking the fleet's arguments (ValueError: one line)."""
    names = vehicle_names(args.vehicles, args.vehicle_names)
    if len(names) > 1:
        check_spacing(args.spacing, 2.0 * load_airframe(airframe).arm_length)
    return names


def build_parser() -> Parser:
    ap = Parser(prog="quadpath", description=__doc__)
    ap.add_argument("--log-level", default="WARNING", help="for the launcher and the programs' logs")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=Parser)

    f = sub.add_parser("fly", help="start sitl + autopilot + guidance, fly a path, print the metrics")
    f.add_argument("--follower", default="nlgl", metavar="REF",
                   help="a registered follower (quadpath list) or module:Class (default nlgl)")
    f.add_argument("--path", default="helix", metavar="REF",
                   help="a registered path (quadpath list), module:callable, or mission (default helix)")
    f.add_argument("--laps", type=float,
                   help="laps to fly (default 2 of a periodic path, 1 of an open one; metrics of the last)")
    f.add_argument("--start", choices=STARTS, default=START_GROUND,
                   help="take off from the ground below the path start (default), or start hovering at it "
                        "as the paper's simulations do (no take-off: ~20 simulated s less)")
    f.add_argument("--finish", choices=FINISHES, default=FINISH_LAND,
                   help="after the laps: land and disarm (default), or end the run there, hovering (no landing)")
    f.add_argument("--params", type=Path, metavar="FILE.toml",
                   help="follower parameters (top-level keys, or [common] and a table named after the follower)")
    f.add_argument("--path-set", type=key_value, action="append", default=[], metavar="KEY=VALUE",
                   help="a path parameter, e.g. radius_m=4 (repeatable)")
    f.add_argument("--waypoints", type=Path, metavar="FILE",
                   help="with --path waypoints: the waypoint file (JSON or 'x y z' lines, paper frame)")
    f.add_argument("--mission", type=Path, metavar="FILE",
                   help="with --path mission: waypoints to upload first (JSON or 'north east down' lines)")
    f.add_argument("--wind", type=wind_spec, default="none", metavar="MODEL", help=f"wind: {WIND_SPELLINGS}")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--sensors", default="ideal", metavar="PROFILE", help=SENSORS_HELP + " (default ideal)")
    f.add_argument("--realtime", action="store_true", help="pace to the wall clock instead of lockstep")
    f.add_argument("--speed", type=float, default=1.0, help="real-time speed factor (with --realtime)")
    f.add_argument("--max-speed", type=float, metavar="FACTOR",
                   help="lockstep, but no faster than FACTOR × real time: to watch it, the same flight")
    f.add_argument("--latency-ms", type=float, default=0.0, help="lockstep link latency, simulated ms")
    f.add_argument("--estimator", choices=ESTIMATORS, default="truth",
                   help="the autopilot's state estimate: ground truth (default) or its EKF (sets QP_EST)")
    f.add_argument("--rate-hz", type=float, help="follower rate (default 50 Hz geometric, 250 Hz BS/FL)")
    f.add_argument("--airframe", default=DEFAULT_AIRFRAME)
    f.add_argument("--set", type=key_value, action="append", default=[], metavar="KEY=VALUE",
                   help="follower parameter or variant, e.g. lookahead_m=0.7 (repeatable, after --params)")
    f.add_argument("--follower-timeout", type=float, default=1.0, metavar="S",
                   help="wall s a follower call may take before it counts as hung (default 1)")
    f.add_argument("--quiet-gcs", action="store_true", help="GCS link sends HEARTBEAT only")
    f.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="sign every MAVLink link with this key (quadpath keygen FILE)")
    f.add_argument("--battery-charge", type=float, default=1.0, metavar="FRACTION",
                   help="the battery's charge at start, 0..1 (default full)")
    f.add_argument("--json", type=Path, help="write the metrics JSON here")
    f.add_argument("--out", type=Path, help="run folder (logs, truth log); default runs/fly-<follower>")
    f.add_argument("--record", type=Path, nargs="?", const=True, metavar="FILE.mcap",
                   help=f"record the flight in MCAP for Foxglove (alone: {FLIGHT_MCAP} in the run folder)")
    f.add_argument("--watch", type=int, nargs="?", const=LIVE_VIEW_PORT, metavar="PORT",
                   help=f"serve a Foxglove live view on ws://127.0.0.1:PORT (default {LIVE_VIEW_PORT})")
    add_fleet_arguments(f, "each flies the path from its own origin, a row to the right of the path start")

    u = sub.add_parser("up", help="start sitl + autopilot (real time) for QGroundControl, MAVProxy, MAVSDK")
    u.add_argument("--lockstep", action="store_true", help="lockstep instead of real time")
    u.add_argument("--speed", type=float, default=1.0, help="real-time speed factor")
    u.add_argument("--max-speed", type=float, metavar="FACTOR",
                   help="with --lockstep: no faster than FACTOR × real time (1: a lockstep stack to fly by hand)")
    u.add_argument("--wind", type=wind_spec, default="none", metavar="MODEL", help=f"wind: {WIND_SPELLINGS}")
    u.add_argument("--seed", type=int, default=0)
    u.add_argument("--sensors", default=UP_SENSORS, metavar="PROFILE", help=SENSORS_HELP + f" (default {UP_SENSORS})")
    u.add_argument("--estimator", choices=ESTIMATORS, default=UP_ESTIMATOR,
                   help=f"the autopilot's state estimate (sets QP_EST; default {UP_ESTIMATOR})")
    u.add_argument("--airframe", default=DEFAULT_AIRFRAME)
    u.add_argument("--spawn", default="0,0,0", help="north,east,down of the vehicle at start")
    u.add_argument("--sim-port", type=int, default=4560)
    u.add_argument("--gcs", default="18570:14550", help="GCS link BIND:REMOTE")
    u.add_argument("--api", default="14580:14540", help="API link BIND:REMOTE")
    u.add_argument("--endpoint", action="append", default=[], help="extra link BIND:REMOTE (repeatable)")
    u.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="the autopilot's signing key file: every link enforces it (it need not exist yet: "
                        "a first SETUP_SIGNING is kept there)")
    u.add_argument("--zenoh-port", type=int, default=7447)
    u.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="autopilot parameter at boot, e.g. NAV_DLL_ACT=2 (repeatable)")
    u.add_argument("--battery-charge", type=float, default=1.0, metavar="FRACTION",
                   help="the battery's charge at start, 0..1 (default full)")
    u.add_argument("--out", type=Path, default=Path("runs/up"), help="log folder")
    u.add_argument("--record", type=Path, metavar="FILE.mcap", help="record truth and statuses in MCAP until stopped")
    u.add_argument("--watch", type=int, nargs="?", const=LIVE_VIEW_PORT, metavar="PORT",
                   help=f"serve a Foxglove live view on ws://127.0.0.1:PORT (default {LIVE_VIEW_PORT})")
    add_fleet_arguments(u, "their origins a row to the north; vehicle i on the ports + i, MAV_SYS_ID i+1")

    r = sub.add_parser("record", help="attach to a running stack over zenoh and record it in MCAP (Foxglove)")
    r.add_argument("file", type=Path, metavar="FILE.mcap")
    add_attach_arguments(r)
    r.add_argument("--duration", type=float, metavar="S", help="stop after S simulated seconds of truth")
    r.add_argument("--wall-timeout", type=float, metavar="S", help="stop after S wall seconds whatever was recorded")

    w = sub.add_parser("watch", help="serve a running stack to Foxglove live (WebSocket on 127.0.0.1)")
    w.add_argument("--port", type=int, default=LIVE_VIEW_PORT, help=f"default {LIVE_VIEW_PORT}")
    add_attach_arguments(w)

    k = sub.add_parser("keygen", help="write a fresh MAVLink 2 signing key file (40 bytes, mode 0600)")
    k.add_argument("file", type=Path)
    k.add_argument("--passphrase", metavar="WORDS",
                   help="derive the key from WORDS as MAVProxy's 'signing key WORDS' does (SHA-256), not at random")
    k.add_argument("--force", action="store_true", help="replace an existing key")

    sub.add_parser("list", help="the followers and paths available (built-in and installed), with their parameters")

    b = sub.add_parser("bench", help="performance figures")
    b.add_argument("--json", type=Path, help="write the figures here")
    b.add_argument("--followers", nargs="*", default=list(FOLLOWERS))
    b.add_argument("--rounds", type=int, default=3, help="interleaved rounds (physics alone, then each follower)")
    b.add_argument("--extras", action="store_true",
                   help="also plain floats vs numpy physics, and NLGL with quiet GCS streams and sleep-only waits")
    b.add_argument("--out", type=Path, default=Path("runs/bench"))
    b.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="fly the rounds' stacks MAVLink 2 signed with this key (quadpath keygen FILE): signing's cost "
                        "in the chain, beside an unsigned run")
    b.add_argument("--soak", action="store_true",
                   help="instead: one long lockstep flight (circle laps): memory per process, lockstep misses, "
                        "the truth log complete")
    b.add_argument("--sim-minutes", type=float, default=60.0, metavar="N",
                   help="simulated minutes of the soak (default 60)")
    b.add_argument("--vehicles", type=int, nargs="+", metavar="N",
                   help="instead: the chain's real-time factor with N vehicles in one world, each N (e.g. 1 2 4)")
    b.add_argument("--fleet-laps", type=float, default=0.5, metavar="LAPS",
                   help="with --vehicles: laps of the helix each flight flies (default 0.5)")
    b.add_argument("--campaign", type=Path, metavar="FILE.toml",
                   help="instead: a campaign file's flights per hour on 1 and 2 local Dask workers, side by side")
    b.add_argument("--workers", type=int, nargs="+", default=[1, 2], help="with --campaign (default 1 2)")

    r = sub.add_parser("response", help="how much of a position error in the estimate reaches the vehicle: the closed "
                                        "loop's frequency response, follower by follower (in one process)")
    r.add_argument("--followers", nargs="+", default=["nlgl", "carrot", "backstepping", "feedback-linearisation"])
    r.add_argument("--omega", nargs="+", type=float, default=list(DEFAULT_OMEGAS), metavar="RAD_S",
                   help="frequencies of the injected error, rad/s")
    r.add_argument("--amplitude", type=float, default=DEFAULT_AMPLITUDE_M, metavar="M",
                   help="of the radial sinusoid (default 0.02 m, px4-sitl's GPS error)")
    r.add_argument("--path", default="helix", help="a path about the world z axis (helix, circle)")
    r.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="an autopilot parameter (e.g. QP_YAW_KD=5), repeatable")
    r.add_argument("--json", type=Path, help="write every point here")

    pl = sub.add_parser("plot", help="PNG figures of a run folder (fly, or an experiment's run), or of every run "
                                     "under a folder")
    pl.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    pl.add_argument("--out", type=Path, help="where the PNGs go (default RUN_DIR/plots; one sub-folder per run)")
    pl.add_argument("--only", nargs="+", metavar="FIGURE",
                    help="just these figures: track_3d distance_yaw speed_altitude motors thrust_torques "
                         "estimate_error wind")

    e = sub.add_parser("experiment", help="the paper's campaigns (Tables 6-7, Figs 7-14), the leaderboard, or the "
                                          "followers on realistic sensing")
    e.add_argument("campaign", choices=("steady", "transient-x", "transient-yaw", "wind", "evidence", "all",
                                        "leaderboard", "realistic"))
    e.add_argument("--out", type=Path, required=True)
    e.add_argument("--followers", nargs="*",
                   help="default: the survey's four (the leaderboard: every registered follower)")
    e.add_argument("--paths", nargs="*", help="leaderboard: the paths (default: every built-in path)")
    e.add_argument("--seeds", nargs="*", type=int,
                   help="leaderboard: the wind seeds (default 1 2); realistic: noise and gust seeds (default 1 2)")
    e.add_argument("--wind", type=wind_spec, default="paper", metavar="MODEL",
                   help="leaderboard: the wind of its wind runs, one history per seed (default paper)")
    e.add_argument("--laps", type=float, help="realistic: laps per flight, metrics of the last (default 2)")
    e.add_argument("--jobs", type=int, default=2, help="stacks run side by side")
    e.add_argument("--keep-truth", action="store_true", help="keep every run's truth log (3.5 MB each)")
    e.add_argument("--sensors", default="ideal", metavar="PROFILE",
                   help=SENSORS_HELP + " for every run (default ideal, the paper's; realistic sets its own)")
    e.add_argument("--record", action="store_true", help="an MCAP file (flight.mcap) in every run's folder")
    e.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                   help="fly on this Dask cluster instead of --jobs local workers (README: Large campaigns)")

    c = sub.add_parser("campaign", help="a sweep from a campaign file (followers x paths x winds x seeds x grids), "
                                        "on Dask workers, resumable (README: Large campaigns)")
    c.add_argument("file", type=Path, metavar="FILE.toml")
    c.add_argument("--out", type=Path, help="results folder (default runs/campaign-<name>)")
    c.add_argument("--jobs", type=int, default=2, help="local worker processes, one stack each (default 2)")
    c.add_argument("--scheduler", metavar="tcp://HOST:PORT", help="an existing Dask cluster instead of --jobs")
    c.add_argument("--keep-truth", action="store_true", help="keep every run's truth log")
    c.add_argument("--list", action="store_true", help="list the runs and their keys; fly nothing")
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    try:
        if args.command == "fly":
            return cmd_fly(args)
        if args.command == "up":
            return cmd_up(args)
        if args.command == "keygen":
            return cmd_keygen(args)
        if args.command == "list":
            from tools.catalogue import print_catalogue

            return print_catalogue()
        if args.command == "bench":
            if args.soak:
                from tools.soak import run_soak

                return run_soak(args)
            if args.vehicles:
                from tools.fleet_bench import run_fleet_bench

                if min(args.vehicles) < 1:
                    print("quadpath bench: error: --vehicles counts must be at least 1", file=sys.stderr)
                    return 2
                return run_fleet_bench(args)
            if args.campaign is not None:
                from tools.campaign_bench import run_campaign_bench

                return run_campaign_bench(args)
            from tools.bench import run_bench

            try:
                for follower in args.followers:
                    follower_class(follower)  # a misspelt name fails here, not as a flight that never flew
            except ValueError as exc:
                print(f"quadpath bench: error: {exc}", file=sys.stderr)
                return 2
            return run_bench(args)
        if args.command == "experiment":
            return cmd_experiment(args)
        if args.command == "campaign":
            from tools.sweep_run import command as cmd_campaign

            return cmd_campaign(args)
        if args.command == "plot":
            return cmd_plot(args)
        if args.command == "response":
            from tools.loop_response import run as run_response

            return run_response(args)
        if args.command in ("record", "watch"):
            from tools.recording.commands import cmd_record, cmd_watch

            return (cmd_record if args.command == "record" else cmd_watch)(args)
    except KeyboardInterrupt:
        print("quadpath: interrupted", file=sys.stderr)
        return 130
    return 2


def cmd_fly(args) -> int:
    def misuse(message: str) -> int:
        print(f"quadpath fly: error: {message}", file=sys.stderr)
        return 2

    if (args.path == MISSION) != (args.mission is not None):
        return misuse("--path mission and --mission FILE go together")
    path_set = dict(args.path_set)
    if args.waypoints is not None:
        if args.path != "waypoints":
            return misuse("--waypoints FILE goes with --path waypoints")
        path_set["waypoints"] = str(args.waypoints.resolve())
    cfg = FlightConfig(follower=args.follower, path=args.path, laps=args.laps or 1.0, start=args.start,
                       finish=args.finish, wind=args.wind,
                       seed=args.seed, lockstep=not args.realtime, speed=args.speed, max_speed=args.max_speed,
                       latency_ms=args.latency_ms,
                       airframe=args.airframe, rate_hz=args.rate_hz,
                       follower_params=str(args.params.resolve()) if args.params else None,
                       follower_set=dict(args.set), path_set=path_set, gcs_streams=not args.quiet_gcs,
                       mission=str(args.mission) if args.mission else None, follower_timeout_s=args.follower_timeout,
                       signing_key=str(args.signing_key) if args.signing_key else None,
                       battery_charge=args.battery_charge, sensors=sensor_profile_argument(args.sensors),
                       estimator=args.estimator, vehicles=args.vehicles, vehicle_names=args.vehicle_names,
                       spacing_m=args.spacing)
    try:
        check_flight(cfg, explicit_laps=args.laps)
        load_key_file(cfg.signing_key)
        if len(check_fleet(args, cfg.airframe)) > 1 and (cfg.mission or args.record or args.watch is not None):
            raise ValueError("--vehicles: a mission, --record and --watch are for one vehicle")
    except (ValueError, FollowerError) as exc:  # unknown names, parameters, refusals: before anything starts
        return misuse(str(exc))
    ceiling = 1.0 if cfg.max_speed is None else cfg.max_speed
    if cfg.laps <= 0 or cfg.speed <= 0 or cfg.follower_timeout_s <= 0 or not ceiling > 0:
        return misuse("--laps, --speed, --max-speed and --follower-timeout must be positive")
    if cfg.max_speed is not None and not cfg.lockstep:
        return misuse("--max-speed caps a lockstep flight; --realtime takes --speed")
    if not 0.0 <= cfg.battery_charge <= 1.0:
        return misuse("--battery-charge must be within 0..1")
    run_dir = args.out or Path("runs") / f"fly-{cfg.follower.replace(':', '-')}"
    print(f"quadpath fly: {cfg.follower} on the {cfg.path}, {cfg.laps:g} laps from {cfg.start} to {cfg.finish}, "
          f"{'lockstep' if cfg.lockstep else 'real time'}, wind {cfg.wind}, sensors {args.sensors}, seed {cfg.seed} "
          f"-> {run_dir}",
          file=sys.stderr, flush=True)
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # as Ctrl-C: the stack is stopped, nothing left
    bar = Progress()  # a terminal sees the flight go by; a pipe or CI log only the result
    try:
        record = run_dir / FLIGHT_MCAP if args.record is True else args.record  # True: --record alone
        metrics = fly(cfg, run_dir, progress=flight_progress(bar, cfg) if bar.enabled else None, mcap=record,
                      watch_port=args.watch)
    except RuntimeError as exc:  # the stack refused the set-up (e.g. the mission upload)
        bar.close()
        print(f"quadpath fly: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: asked for, so a clean stop (issue 10 §3), not a failure
        bar.close()
        print(f"quadpath fly: stopped on request; the flight did not finish (logs in {run_dir})", file=sys.stderr)
        return 0
    finally:
        bar.close()
    if metrics.get("casualty_report"):
        print(f"quadpath fly: {metrics['casualty_report']}", file=sys.stderr)
    print(format_metrics(metrics) if "vehicles" not in metrics else format_fleet_metrics(metrics))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(metrics, indent=2))
    return 0 if metrics.get("completed") else 1


def flight_progress(bar: Progress, cfg: FlightConfig):
    """The fly status line: the guidance's status and, while it follows, the wall time to the path's end."""
    course = cfg.course()
    rate = Rate()

    def show(status: dict) -> None:
        text = progress_text(status).strip()
        gamma = status.get("gamma")
        if course is not None and status.get("phase") == "follow" and isinstance(gamma, (int, float)):
            left = rate.left(gamma - course.gamma_start, course.gamma_end - course.gamma_start)
            text += f"  · ~{clock(left)} to the path's end" if left is not None else ""
        bar.update(text)
    return show


def check_flight(cfg: FlightConfig, explicit_laps: float | None) -> None:
    """Everything the guidance will check, checked here first, so misuse costs no process: the
    follower and path exist, their parameters are known and in range, the follower takes the path.
    Fills the default laps (2 of a periodic path, 1 of an open one)."""
    cls = follower_class(cfg.follower)
    given = read_params_file(cfg.follower_params, cls.name) if cfg.follower_params else {}
    given.update(cfg.follower_set)
    if cfg.rate_hz:
        given["rate_hz"] = cfg.rate_hz
    cls.resolve_params(given)
    if cfg.mission is not None:
        load_mission(cfg.mission)  # a bad file fails before anything starts
        load_sensor_profile(cfg.sensors)
        cfg.laps = explicit_laps or 1.0
        cfg.spawn()  # a mission cannot start hovering
        return
    from guidance.registry import build_path

    path = build_path(cfg.path, cfg.path_set)
    cfg.laps = explicit_laps or (2.0 if path.periodic else 1.0)
    cls(path.for_laps(cfg.laps), given, load_airframe(cfg.airframe))  # the follower's own refusals
    load_sensor_profile(cfg.sensors)  # a bad profile fails here, in one line
    cfg.spawn()  # a hover start below the ground


def sensor_profile_argument(text: str) -> str:
    """A profile name as given, a .toml file as an absolute path (the simulator may run elsewhere)."""
    return str(Path(text).resolve()) if text.endswith(".toml") else text


_fmt = partial(number, missing="-")  # a terminal's empty cell is plain ASCII


def format_metrics(m: dict) -> str:
    lines = [f"{m.get('follower')} on the {m.get('path')}: {'completed' if m.get('completed') else 'NOT completed'}"
             + (f" ({m['failure']})" if m.get("failure") else "")]
    head = f"{'lap':>5} {'time s':>8} {'mean d m':>9} {'max d m':>8} {'|yaw| °':>8} {'speed m/s':>9} {'effort %/s':>10}"
    lines.append(head)
    for lap in m.get("laps", []):
        lines.append(f"{lap['lap']:>5} {_fmt(lap['lap_time_s'], '8.2f')} {_fmt(lap['mean_distance_m'], '9.4f')} "
                     f"{_fmt(lap['max_distance_m'], '8.4f')} {_fmt(lap['mean_abs_yaw_error_deg'], '8.2f')} "
                     f"{_fmt(lap['mean_speed_mps'], '9.3f')} {_fmt(lap['control_effort'], '10.2f')}")
    paper = m.get("paper_table6")
    if paper:
        lines.append(f"{'paper':>5} {_fmt(paper['lap_time_s'], '8.2f')} {_fmt(paper['mean_distance_m'], '9.4f')} "
                     f"{'-':>8} {_fmt(paper['mean_abs_yaw_error_deg'], '8.2f')} "
                     f"{_fmt(paper['mean_speed_mps'], '9.3f')}")
    lines.append(f"compute {_fmt(m.get('compute_us_mean'), '.1f')} µs/call · sim {_fmt(m.get('sim_time_s'), '.1f')} s"
                 f" · wall {_fmt(m.get('wall_time_s'), '.1f')} s · {_fmt(m.get('realtime_factor'), '.1f')}× real time")
    return "\n".join(lines)


def format_fleet_metrics(m: dict) -> str:
    """``fly --vehicles N``: one row per vehicle (its last lap, as a single flight's contract keys),
    then the minimum separation and any contact."""
    lines = [f"{m.get('follower')} on the {m.get('path')}, {m.get('vehicle_count')} vehicles: "
             f"{'all completed' if m.get('completed') else 'NOT all completed'}"]
    lines.append(f"{'vehicle':>8} {'done':>4} {'time s':>8} {'mean d m':>9} {'max d m':>8} {'|yaw| °':>8} "
                 f"{'speed m/s':>9} {'effort %/s':>10}")
    for v in m.get("vehicles", []):
        lines.append(f"{v.get('vehicle'):>8} {'yes' if v.get('completed') else 'no':>4} "
                     f"{_fmt(v.get('lap_time_s'), '8.2f')} {_fmt(v.get('mean_distance_m'), '9.4f')} "
                     f"{_fmt(v.get('max_distance_m'), '8.4f')} {_fmt(v.get('mean_abs_yaw_error_deg'), '8.2f')} "
                     f"{_fmt(v.get('mean_speed_mps'), '9.3f')} {_fmt(v.get('control_effort'), '10.2f')}"
                     + (f"  ({v['failure']})" if v.get("failure") else ""))
    pair = m.get("min_separation_pair") or ["-", "-"]
    touch = _fmt(m.get("contact_distance_m"), ".3f")
    lines.append(f"minimum separation {_fmt(m.get('min_separation_m'), '.3f')} m ({pair[0]}-{pair[1]} at "
                 f"t = {_fmt(m.get('min_separation_t_s'), '.2f')} s); contacts (< {touch} m): "
                 f"{len(m.get('contacts') or [])}")
    for c in m.get("contacts") or []:
        lines.append(f"  contact {c['pair'][0]}-{c['pair'][1]} from t = {c['t_s']:.2f} s to "
                     f"{_fmt(c.get('until_s'), '.2f')} s, {c['min_distance_m']:.3f} m at the closest")
    lines.append(f"sim {_fmt(m.get('sim_time_s'), '.1f')} s · wall {_fmt(m.get('wall_time_s'), '.1f')} s · "
                 f"{_fmt(m.get('realtime_factor'), '.1f')}× real time")
    return "\n".join(lines)


def cmd_experiment(args) -> int:
    """``quadpath experiment CAMPAIGN --out DIR [--followers ...] [--jobs N]``."""
    from tools.experiments import (  # the stacks' imports, only here
        CAMPAIGN_ORDER,
        drop_truth_logs,
        run_campaigns,
    )

    sensors = sensor_profile_argument(getattr(args, "sensors", "ideal"))
    try:
        load_sensor_profile(sensors)
    except ValueError as exc:
        print(f"quadpath experiment: error: {exc}", file=sys.stderr)
        return 2
    if args.campaign == "leaderboard":
        return cmd_leaderboard(args, sensors)
    if args.campaign == "realistic":
        return cmd_realistic(args)
    names = list(CAMPAIGN_ORDER) if args.campaign == "all" else [args.campaign]
    summary = run_campaigns(names, args.out, args.followers or list(FOLLOWERS), args.jobs,
                            getattr(args, "log_level", "WARNING"), sensors=sensors,
                            scheduler=getattr(args, "scheduler", None))
    if getattr(args, "record", False):
        record_runs(Path(args.out))
    if not getattr(args, "keep_truth", False):
        drop_truth_logs(Path(args.out), names)
    print_tables(summary)
    failed = [r for c in summary["flown"] for r in summary["campaigns"][c].get("failed_runs", [])]
    print(f"quadpath experiment {args.campaign}: {len(summary['flown'])} campaign(s), "
          f"{summary['wall_time_s']:.0f} s wall with {summary['jobs']} stack(s); report: {Path(args.out) / 'report.md'}"
          + (f"; FAILED runs: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


# (key, our cell, the paper's cell) of each "ours/paper" column
TABLE6_COLUMNS = (("lap_time_s", "7.2f", "<7.2f"), ("mean_distance_m", "9.2e", "<9.4f"),
                  ("mean_abs_yaw_error_deg", "6.2f", "<6.2f"), ("mean_speed_mps", "6.3f", "<6.3f"),
                  ("computational_effort", "6.2f", "<6.2f"))
TABLE7_COLUMNS = (("mean_distance_m", "7.4f", "<7.4f"), ("mean_abs_yaw_error_deg", "7.2f", "<7.2f"),
                  ("mean_speed_mps", "6.3f", "<6.3f"), ("gamma_travelled", "7.2f", "<7.2f"))


def print_ours_paper(table: dict, columns) -> None:
    for f, v in table.items():
        o, p = v["ours"], v["paper"] or {}
        print(f"{f:24} " + " ".join(f"{_fmt(o.get(k), ours)}/{_fmt(p.get(k), paper)}" for k, ours, paper in columns))


def cmd_leaderboard(args, sensors: str = "ideal") -> int:
    from tools.experiments.leaderboard import PATHS, WIND_SEEDS, LeaderboardCampaign, run_leaderboard

    try:
        campaign = LeaderboardCampaign(tuple(args.paths or PATHS), tuple(args.seeds or WIND_SEEDS), args.wind)
        results = run_leaderboard(args.out, args.followers, args.jobs, getattr(args, "log_level", "WARNING"),
                                  campaign, sensors=sensors, scheduler=getattr(args, "scheduler", None))
    except ValueError as exc:  # an unknown follower or path: nothing flown
        print(f"quadpath experiment leaderboard: error: {exc}", file=sys.stderr)
        return 2
    if getattr(args, "record", False):
        record_runs(Path(args.out))
    print(f"{'#':>2} {'follower':<24} {'completed':>9} {'mean d m':>9} {'|yaw| °':>8} {'lap s':>7} {'µs/call':>8}")
    for e in results["ranking"]:
        print(f"{e['place']:>2} {e['follower']:<24} {e['completed']:>4}/{e['runs']:<4} "
              f"{_fmt(e['mean_distance_m'], '9.4f')} {_fmt(e['mean_abs_yaw_error_deg'], '8.2f')} "
              f"{_fmt(e['lap_time_s'], '7.1f')} {_fmt(e['compute_us_mean'], '8.0f')}")
    report = Path(args.out) / "leaderboard" / "report.md"
    print(f"quadpath experiment leaderboard: {len(results['rows'])} runs, {results['total_wall_time_s']:.0f} s wall "
          f"with {args.jobs} stack(s); report: {report}")
    return 0


def cmd_realistic(args) -> int:
    from guidance.registry import FOLLOWER_GROUP, entries
    from tools.experiments.realistic import LAPS, NAME, SEEDS, run_realistic

    followers = args.followers or list(entries(FOLLOWER_GROUP))  # the survey's four and every other registered
    try:
        for f in followers:
            follower_class(f)  # an unknown name fails here, before anything flies
    except (ValueError, FollowerError) as exc:
        print(f"quadpath experiment realistic: error: {exc}", file=sys.stderr)
        return 2
    results = run_realistic(args.out, followers, tuple(args.seeds or SEEDS), args.jobs, laps=args.laps or LAPS,
                            scheduler=getattr(args, "scheduler", None))
    if getattr(args, "record", False):
        record_runs(Path(args.out))
    if not getattr(args, "keep_truth", False):
        for log_file in (Path(args.out) / NAME / "runs").glob("*/truth.bin"):
            log_file.unlink()
    conditions = [c["name"] for c in results["conditions"]]
    print(f"{'follower':<24}" + "".join(f"{c[:30]:>32}" for c in conditions))
    for f in followers:
        cells = []
        for c in conditions:
            e = results["table"][c][f]
            cells.append(f"{_fmt(e['mean_distance_m'], '.4f')} m ({e['completed']}/{e['runs']})")
        print(f"{f:<24}" + "".join(f"{cell:>32}" for cell in cells))
    report = Path(args.out) / NAME / "report.md"
    failed = results["failed_runs"]
    print(f"quadpath experiment realistic: {len(results['rows'])} flights, {results['wall_time_s']:.0f} s wall with "
          f"{args.jobs} stack(s); report: {report}" + (f"; FAILED runs: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


def record_runs(out: Path) -> None:
    """``experiment --record``: flight.mcap in every run folder that kept its truth log and flight record."""
    from tools.recording.run_folder import record_run

    for truth in sorted(out.rglob("truth.bin")):
        if (truth.parent / "guidance.json").exists():
            record_run(truth.parent, truth.parent / FLIGHT_MCAP)


def print_tables(summary: dict) -> None:
    """Tables 6 and 7 and the transient t_conv of the campaigns this invocation flew."""
    c = summary["campaigns"]
    if "steady" in c and "steady" in summary["flown"]:
        print("Table 6 (ours / paper)")
        print(f"{'':24} {'lap s':>15} {'mean d m':>19} {'|e_psi| deg':>13} {'speed m/s':>13} {'effort':>13}")
        print_ours_paper(c["steady"]["table6"], TABLE6_COLUMNS)
    if "wind" in c and "wind" in summary["flown"]:
        print("Table 7 (ours / paper)")
        print(f"{'':24} {'mean d m':>15} {'|e_psi| deg':>15} {'speed m/s':>13} {'gamma':>15}")
        print_ours_paper(c["wind"]["table7"], TABLE7_COLUMNS)
    for name in ("transient-x", "transient-yaw"):
        if name in c and name in summary["flown"]:
            print(f"{name}: t_conv s (d_ss ours), per initial condition")
            for f, v in c[name]["table"].items():
                cells = [_fmt(i["t_conv_s"], '5.1f') if i else "-" for i in v["own_d_ss"]]
                print(f"  {f:24} " + " ".join(f"{x:>5}" for x in cells))


def cmd_plot(args) -> int:
    """``quadpath plot RUN_DIR [--out DIR]``: the figures, then a table of the files written."""
    from tools.plots.run import PLOTS, RunFolderError, plot_folder  # matplotlib only when plotting

    out = args.out or args.run_dir / PLOTS
    bar = Progress()
    try:
        with bar:
            written, skipped = plot_folder(args.run_dir, out, bar.update if bar.enabled else None, args.only)
    except RunFolderError as exc:
        print(f"quadpath plot: error: {exc}", file=sys.stderr)
        return 2
    for why in skipped:
        print(f"quadpath plot: skipped {why}", file=sys.stderr)
    width = max((len(str(p.relative_to(out))) for p, _ in written), default=4)
    print(f"quadpath plot: {len(written)} figure(s) in {out}")
    for path, what in written:
        print(f"  {str(path.relative_to(out)):<{width}}  {path.stat().st_size / 1024:6.0f} KB  {what}")
    return 0 if written else 1


def cmd_keygen(args) -> int:
    """``quadpath keygen FILE``: a random 32-byte secret (or MAVProxy's from a passphrase) and the
    current timestamp, in PX4's format."""
    if args.file.exists() and not args.force:
        print(f"quadpath keygen: error: {args.file} exists (--force replaces it; every party needs the new key)",
              file=sys.stderr)
        return 2
    try:
        key = SigningKey.generate() if args.passphrase is None else SigningKey.from_passphrase(args.passphrase)
    except UnicodeEncodeError:
        print("quadpath keygen: error: MAVProxy's passphrases are ASCII", file=sys.stderr)
        return 2
    write_key(args.file, key)
    print(f"quadpath keygen: wrote {args.file} (mode 0600); pass it as --signing-key to quadpath up/fly")
    return 0


def port_pair_text(text: str) -> tuple[int, int]:
    try:
        bind, remote = (int(v) for v in text.split(":"))
    except ValueError:
        raise ValueError(f"--endpoint must be BIND:REMOTE ports, not {text!r}") from None
    return bind, remote


def print_fleet_ports(stack: Stack, extra_ports) -> None:
    """``up --vehicles N``: each vehicle's system id and ports (quadpath_interfaces.fleet)."""
    print(f"  {'vehicle':<8} {'sys id':>6} {'sim':>6} {'GCS bind -> remote':>19} {'API bind -> remote':>19}  extra")
    for i, name in enumerate(stack.names):
        p = stack.ports.vehicle(i)
        extra = ", ".join(f"{bind + i} -> {remote}" for bind, remote in extra_ports)
        print(f"  {name:<8} {system_id(i):>6} {p.sim:>6} {p.gcs_bind:>8} -> {p.gcs_remote:<8} "
              f"{p.api_bind:>8} -> {p.api_remote:<8}  {extra}")
    print(f"  one ground station on udp 127.0.0.1:{stack.ports.gcs_remote} sees every vehicle (system ids "
          f"1..{stack.count})")


def cmd_up(args) -> int:
    try:
        gcs_bind, gcs_remote = (int(v) for v in args.gcs.split(":"))
        api_bind, api_remote = (int(v) for v in args.api.split(":"))
    except ValueError:
        print("quadpath up: error: --gcs/--api must be BIND:REMOTE ports", file=sys.stderr)
        return 2
    sensors = sensor_profile_argument(args.sensors)
    try:
        load_sensor_profile(sensors)
    except ValueError as exc:
        print(f"quadpath up: error: {exc}", file=sys.stderr)
        return 2
    try:
        names = check_fleet(args, args.airframe)
        if len(names) > 1 and (args.record is not None or args.watch is not None):
            raise ValueError("--record and --watch attach to one vehicle: with --vehicles, run quadpath record|watch "
                             "--vehicle NAME beside it")
        extra_ports = [port_pair_text(e) for e in args.endpoint]
    except ValueError as exc:
        print(f"quadpath up: error: {exc}", file=sys.stderr)
        return 2
    if args.max_speed is not None and not (args.lockstep and args.max_speed > 0):
        print("quadpath up: error: --max-speed is a positive ceiling for --lockstep (real time takes --speed)",
              file=sys.stderr)
        return 2
    ports = StackPorts(args.sim_port, gcs_bind, gcs_remote, api_bind, api_remote, args.zenoh_port)
    mode = pace_arguments(args.lockstep, args.speed, args.max_speed)
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    with Stack(args.out, ports, names=names, spacing_m=args.spacing) as stack:
        stack.start_sitl("--spawn", args.spawn, "--wind", args.wind, "--seed", str(args.seed),
                         "--sensors", sensors, "--airframe", args.airframe, *mode)
        extra = estimate_params(args.estimator, sensors)  # before --param: a user's own EKF2_* values win
        extra += [a for p in args.param for a in ("--param", p)] + ["--battery-charge", str(args.battery_charge)]
        if args.signing_key is not None:
            extra += ["--signing-key", str(args.signing_key.resolve())]
        for i, name in enumerate(names):  # vehicle i: its extra endpoints bound at BIND+i, as its other links
            endpoints = [a for bind, remote in extra_ports for a in ("--endpoint", f"{bind + i}:{remote}")]
            stack.start_autopilot("--airframe", args.airframe, "--tlog",
                                  str(vehicle_file(args.out / "gcs.tlog", name, len(names))), *extra, *endpoints,
                                  index=i)
        time.sleep(0.5)
        if (dead := stack.casualty()) is not None:
            print("quadpath up: the stack did not start: " + stack.stop_after_casualty(dead, grace_s=0.0),
                  file=sys.stderr)
            return 1
        pace = (f"real time ×{args.speed:g}" if not args.lockstep else
                f"lockstep, at most ×{args.max_speed:g}" if args.max_speed is not None else "lockstep")
        print(f"quadpath up: {pace}, sensors {args.sensors}, "
              f"estimator {args.estimator}, "
              f"logs in {args.out}")
        if len(names) == 1:
            print(f"  GCS  (QGroundControl, MAVProxy)  udp 127.0.0.1:{gcs_remote}   (autopilot binds {gcs_bind})")
            print(f"  API  (MAVSDK, pymavlink)          udp 127.0.0.1:{api_remote}   (autopilot binds {api_bind})")
            for e in args.endpoint:
                print(f"  extra                             udp {e}")
        else:
            print_fleet_ports(stack, extra_ports)
        print(f"  zenoh truth + sim control         tcp/127.0.0.1:{args.zenoh_port}  "
              + ", ".join(f"quadpath/{n}/..." for n in names))
        print(f"  GCS link telemetry log            {vehicle_file(args.out / 'gcs.tlog', names[-1], len(names))}"
              f"{' (one per vehicle)' if len(names) > 1 else ''}  (mavlogdump.py reads it)")
        if args.signing_key is not None:
            state = "every link signed" if args.signing_key.exists() else "no key yet: a first SETUP_SIGNING sets it"
            print(f"  MAVLink 2 signing                 {args.signing_key}  ({state})")
        print("  processes                         " + ", ".join(
            f"{name} pid {proc.pid}" for name, proc in stack.processes.items()))
        attached = Attachments(args.record, args.watch, stack.ports.zenoh_endpoint, stack.vehicle)
        if args.record is not None:
            print(f"  MCAP recording (Foxglove)         {args.record}")
        if args.watch is not None:
            print(f"  Foxglove live view                ws://127.0.0.1:{attached.view.view.port}")
        print("  Ctrl-C stops", flush=True)
        dead = None
        try:
            while not stopping and (dead := stack.casualty()) is None:
                time.sleep(0.2)
        except KeyboardInterrupt:  # Ctrl-C: a clean stop of everything, as SIGTERM
            dead = None
        finally:
            attached.close()
        if dead is not None:
            print("quadpath up: " + stack.stop_after_casualty(dead), file=sys.stderr)
            return 1
    print("quadpath up: stopped")
    return 0

if __name__ == "__main__":
    sys.exit(main())
