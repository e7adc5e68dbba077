"""``python -m sitl``: the vehicle simulator, owner of simulated time."""

from __future__ import annotations

import argparse
import gc
import logging
import math
import signal
import sys
from pathlib import Path

from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, load_airframe
from quadpath_interfaces.bus import DEFAULT_ENDPOINT, DEFAULT_VEHICLE, open_session
from quadpath_interfaces.fleet import (
    DEFAULT_SPACING_M,
    check_spacing,
    origins_ned,
    vehicle_file,
    vehicle_home,
    vehicle_names,
)
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import COMP_SIMULATOR, LOOPBACK, SPIN_US, UdpEndpoint
from quadpath_interfaces.truth import AIR_VELOCITY_COLUMNS
from sitl.hil_link import HilServer, RunLimits, Vehicle
from sitl.sensor_profile import DEFAULT_PROFILE, builtin_profiles, load_sensor_profile
from sitl.sensors import SensorSuite
from sitl.separation import SeparationMonitor
from sitl.simulation import InitialState, Simulation
from sitl.truth import TruthRecorder
from sitl.wind import WIND_SPELLINGS, check_wind_spec, make_wind

log = logging.getLogger("sitl")


def wind_spec(text: str) -> str:
    """argparse type of ``--wind``: the spelling if it names a model, else argparse's one-line error."""
    try:
        return check_wind_spec(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m sitl", description=__doc__)
    ap.add_argument("--port", type=int, default=4560,
                    help="UDP port of the simulator protocol (default 4560; vehicle i of several: PORT+i)")
    ap.add_argument("--vehicles", type=int, default=1, metavar="N",
                    help="vehicles in the world, stepped on one clock (default 1)")
    ap.add_argument("--vehicle-names", metavar="A,B,...",
                    help="their names in the zenoh keys (default: --vehicle alone, quad0..quad{N-1} for several)")
    ap.add_argument("--spacing", type=float, default=DEFAULT_SPACING_M, metavar="M",
                    help=f"m between neighbours' origins (default {DEFAULT_SPACING_M:g}, PX4's Gazebo row)")
    ap.add_argument("--row-bearing-deg", type=float, default=0.0, metavar="DEG",
                    help="the row's bearing from north: vehicle i's origin is i*spacing along it (default 0)")
    ap.add_argument("--airframe", default=DEFAULT_AIRFRAME, help="airframe name or .toml file")
    ap.add_argument("--home", type=Home.parse, default=Home(), help="lat,lon,alt of the local origin")
    ap.add_argument("--spawn", default="0,0,0", help="initial position north,east,down in m")
    ap.add_argument("--spawn-yaw-deg", type=float, default=0.0, help="initial yaw (NED, deg)")
    ap.add_argument("--airborne", action="store_true", help="start in hover instead of on the ground")
    ap.add_argument("--wind", type=wind_spec, default="none", help=f"wind model: {WIND_SPELLINGS}")
    ap.add_argument("--seed", type=int, default=0, help="seed of the wind's and the sensors' random generators")
    ap.add_argument("--sensors", default=DEFAULT_PROFILE, metavar="PROFILE",
                    help=f"sensor profile: {', '.join(builtin_profiles())} or a .toml file (default {DEFAULT_PROFILE})")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="lockstep", action="store_true", default=True,
                      help="step as fast as the autopilot answers (default)")
    mode.add_argument("--realtime", dest="lockstep", action="store_false", help="pace steps to the wall clock")
    ap.add_argument("--speed", type=float, default=1.0, help="real-time speed factor")
    ap.add_argument("--max-speed", type=float, metavar="FACTOR",
                    help="lockstep, but no faster than FACTOR × real time (default: as fast as the autopilot answers)")
    ap.add_argument("--truth-log", type=Path, help="write the ground-truth log of every HIL step here "
                                                   "(several vehicles: one each, FILE's stem + _NAME)")
    ap.add_argument("--summary", type=Path, help="write the run summary (times, real-time factor) here")
    ap.add_argument("--end-after-disarm", type=float, help="end the run this many simulated s after disarm")
    ap.add_argument("--max-sim-time", type=float, help="end the run at this simulated time (s)")
    ap.add_argument("--vehicle", default=DEFAULT_VEHICLE, help="name in the zenoh keys")
    ap.add_argument("--zenoh-listen", default=DEFAULT_ENDPOINT, help="zenoh endpoint to listen on")
    ap.add_argument("--zenoh-connect", action="append", default=[], help="zenoh endpoints to connect to")
    ap.add_argument("--no-zenoh", action="store_true", help="no truth stream or simulation control")
    ap.add_argument("--truth-every", type=int, default=1, help="publish truth every N HIL steps")
    ap.add_argument("--spin-us", type=float, default=SPIN_US,
                    help="poll this long without sleeping for each actuator reply (0: always sleep)")
    ap.add_argument("--log-level", default="INFO")
    args = ap.parse_args(argv)
    try:
        n, e, d = (float(v) for v in args.spawn.split(","))
    except ValueError:
        ap.error(f"--spawn must be north,east,down, not {args.spawn!r}")
    args.initial = InitialState(n, e, d, math.radians(args.spawn_yaw_deg), args.airborne)
    if args.speed <= 0:
        ap.error("--speed must be positive")
    if args.max_speed is not None and (args.max_speed <= 0 or not args.lockstep):
        ap.error("--max-speed is a positive ceiling for lockstep (real time takes --speed)")
    try:
        given = args.vehicle_names.split(",") if args.vehicle_names else None
        args.names = [args.vehicle] if args.vehicles == 1 and not given else vehicle_names(args.vehicles, given)
        args.origins = origins_ned(args.vehicles, args.spacing, math.radians(args.row_bearing_deg))
    except ValueError as exc:
        ap.error(str(exc))
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s sitl %(levelname)s %(message)s")
    try:
        airframe = load_airframe(args.airframe)
    except (ValueError, OSError) as exc:
        log.error("%s", exc)
        return 2
    try:
        load_sensor_profile(args.sensors)
    except ValueError as exc:  # SensorProfileError: one line naming the file and key
        log.error("%s", exc)
        return 2
    count = len(args.names)
    if count > 1:
        try:
            check_spacing(args.spacing, 2.0 * airframe.arm_length)
        except ValueError as exc:
            log.error("%s", exc)
            return 2
    session = None
    if not args.no_zenoh:
        session = open_session(listen=[args.zenoh_listen], connect=args.zenoh_connect)
    vehicles: list[Vehicle] = []
    try:
        for i, (name, origin) in enumerate(zip(args.names, args.origins)):
            vehicle = make_vehicle(args, airframe, i, name, origin, session)
            if vehicle is None:
                return 2
            vehicles.append(vehicle)
        separation = SeparationMonitor(args.names, [airframe.arm_length] * count) if count > 1 else None
        server = HilServer(vehicles, lockstep=args.lockstep, speed=args.speed, max_speed=args.max_speed,
                           limits=RunLimits(args.end_after_disarm, args.max_sim_time),
                           summary_path=args.summary, spin_s=args.spin_us * 1e-6, separation=separation)

        def stop(signum, _frame):
            log.info("signal %d: stopping", signum)
            server.finished = True

        signal.signal(signal.SIGTERM, stop)
        signal.signal(signal.SIGINT, stop)
        gc.freeze()  # what start-up built lives for the run: keep it out of every collection
        server.run()
    finally:
        for vehicle in vehicles:
            vehicle.link.close()
        if session is not None:
            session.close()
    return 0


def make_vehicle(args, airframe, index: int, name: str, origin: tuple, session) -> Vehicle | None:
    """Vehicle ``index`` of the world: its simulation at its spawn (local frame), sensors about its
    own home, truth log, control plane and link on port PORT+index (None: an error, logged)."""
    count = len(args.names)
    home = vehicle_home(args.home, origin)
    try:
        # several vehicles: independent sensor noise, one stream family per vehicle (the first keeps the run's)
        sensors = SensorSuite(home, load_sensor_profile(args.sensors), seed=args.seed, vehicle_index=index)
    except ValueError as exc:  # SensorProfileError: one line naming the file and key; or a negative seed
        log.error("%s", exc)
        return None
    wind = make_wind(args.wind, args.seed)  # the same air for all: each vehicle's own copy of the one history
    sim = Simulation(airframe, wind)
    try:
        sim.place(args.initial)
    except ValueError as exc:
        log.error("%s", exc)
        return None
    control = None
    if session is not None:
        from sitl.control_plane import ControlPlane

        control = ControlPlane(session, name)
    header = {
        "airframe": airframe.name,
        "home": list(home),
        "initial_state": {"position_ned": [args.initial.north, args.initial.east, args.initial.down],
                          "yaw_deg": args.spawn_yaw_deg, "airborne": args.airborne},
        "wind": wind.describe(),
        **sensors.header_entry(),
        "physics_dt_s": sim.dt,
        "hil_period_us": sim.hil_period_us,
        "start_time_s": 0.0,
    }
    if count > 1:  # where this vehicle's local frame sits in the world (fleet): only among several
        header["fleet"] = {"vehicle": name, "index": index, "vehicles": list(args.names), "origin_ned": list(origin),
                           "world_home": list(args.home)}
    truth_log = vehicle_file(args.truth_log, name, count) if args.truth_log else None
    recorder = TruthRecorder(truth_log, header, session, name, args.truth_every,
                             extra_columns=AIR_VELOCITY_COLUMNS if wind.kind == "velocity" else ())
    port = args.port + index
    try:
        endpoint = UdpEndpoint((LOOPBACK, port), None, system_id=1, component_id=COMP_SIMULATOR, name="hil")
    except OSError as exc:
        log.error("cannot bind udp %s:%d: %s", LOOPBACK, port, exc)
        return None
    return Vehicle(name, sim, endpoint, sensors, recorder, control, origin_ned=tuple(origin),
                   label=f"{name}: " if count > 1 else "")


if __name__ == "__main__":
    sys.exit(main())
