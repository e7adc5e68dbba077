"""``python -m guidance``: the offboard client (a companion computer) that flies a path with one of the
path followers over the autopilot's API link."""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
from pathlib import Path

from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, load_airframe
from guidance.flight_plan import PathFlight, Phase, flight_document
from guidance.followers import FOLLOWERS, PARAMS_FILE, FollowerError, follower_params, make_follower
from guidance.offboard import LinkLost, OffboardLink
from guidance.path_choice import PATHS, build_path
from quadpath_interfaces.bus import DEFAULT_ENDPOINT, DEFAULT_VEHICLE, guidance_status_key, open_session

log = logging.getLogger("guidance")


def assignment(text: str) -> tuple[str, object]:
    key, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, not {text!r}")
    try:
        return key.strip(), float(value)
    except ValueError:
        return key.strip(), value.strip()


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m guidance", description=__doc__)
    ap.add_argument("--follower", choices=list(FOLLOWERS), default="nlgl")
    ap.add_argument("--path", choices=PATHS, default="helix")
    ap.add_argument("--laps", type=float, default=2.0, help="laps of the path to fly (default 2)")
    ap.add_argument("--rate-hz", type=float, help="follower rate (default: the follower's own, 50 or 250 Hz)")
    ap.add_argument("--params", default=str(PARAMS_FILE), help="follower parameter file (Table 4)")
    ap.add_argument("--set", type=assignment, action="append", default=[], metavar="KEY=VALUE",
                    help="override a follower parameter or variant (repeatable)")
    ap.add_argument("--airframe", default=DEFAULT_AIRFRAME, help="model for the control-oriented followers")
    ap.add_argument("--bind-port", type=int, default=14540, help="local UDP port (the API link's remote)")
    ap.add_argument("--autopilot-port", type=int, default=14580, help="the autopilot's API port")
    ap.add_argument("--system-id", type=int, default=1, help="the vehicle's system id")
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", dest="lockstep", action="store_true", default=True)
    mode.add_argument("--realtime", dest="lockstep", action="store_false")
    ap.add_argument("--serve", action="store_true",
                    help="serve a campaign's runs from quadpath/<vehicle>/guidance/run instead of one flight")
    ap.add_argument("--record", type=Path, help="write the flight record (events, compute time) here")
    ap.add_argument("--connect-timeout", type=float, default=30.0, help="wall s to wait for the autopilot")
    ap.add_argument("--sample-timeout", type=float, default=10.0, help="wall s without telemetry = link lost")
    ap.add_argument("--max-sim-time", type=float, default=600.0, help="give up after this simulated time")
    ap.add_argument("--vehicle", default=DEFAULT_VEHICLE)
    ap.add_argument("--zenoh-connect", action="append", default=None)
    ap.add_argument("--no-zenoh", action="store_true")
    ap.add_argument("--log-level", default="INFO")
    args = ap.parse_args(argv)
    if args.laps <= 0:
        ap.error("--laps must be positive")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s guidance %(levelname)s %(message)s")
    try:
        params = follower_params(args.follower, args.params, dict(args.set))
        rate = args.rate_hz or float(params.get("rate_hz", 0)) or None
        airframe = load_airframe(args.airframe)
        link = OffboardLink(args.bind_port, args.autopilot_port, args.system_id, airframe=airframe)
    except (ValueError, OSError) as exc:
        log.error("%s", exc)
        return 2
    session = None
    status_pub = None
    if not args.no_zenoh:
        session = open_session(connect=args.zenoh_connect or [DEFAULT_ENDPOINT])
        status_pub = session.declare_publisher(guidance_status_key(args.vehicle))
    stopping = []

    def stop(signum, _frame):
        stopping.append(signum)

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    flight = None
    code = 1
    if args.serve:
        return serve(args, link, session, airframe, stopping)
    try:
        link.connect(args.connect_timeout)
        path, lap_gamma = build_path(args.path, args.laps, link)
        follower = make_follower(args.follower, path, params, airframe)
        rate = rate or follower.default_rate_hz
        interval_us = int(round(1e6 / rate))
        link.configure_streams(interval_us)
        if args.lockstep:
            link.register_lockstep(interval_us)
        flight = PathFlight(link, follower, args.laps, lap_gamma)
        log.info("flying %s on the %s, %g laps, follower at %g Hz, %s", follower.name, args.path, args.laps,
                 rate, "lockstep" if args.lockstep else "real time")
        next_status = 0.0
        while not flight.finished and not stopping:
            state = link.next_sample(args.sample_timeout)
            if state.t > args.max_sim_time:
                flight._fail(state.t, f"simulated time limit {args.max_sim_time} s")
                break
            messages, setpoint = flight.step(state)
            if flight.finished:
                link.leave_lockstep(state, messages, setpoint)
                break
            link.answer(state, messages, setpoint)
            if status_pub is not None and state.t >= next_status:
                next_status = state.t + 0.1
                status_pub.put(json.dumps({"t": state.t, "phase": flight.phase.value, **follower.status()}))
        code = 0 if flight.phase == Phase.DONE and flight.record.failure is None else 1
    except (LinkLost, FollowerError, ValueError) as exc:
        log.error("%s", exc)
        code = 1
    finally:
        if flight is not None and args.record:
            write_record(args.record, args, params, flight, rate)
        link.close()
        if session is not None:
            session.close()
    if stopping:
        log.info("stopped by signal")
    return code


def serve(args, link, session, airframe, stopping: list) -> int:
    if session is None:
        log.error("--serve takes its runs over zenoh: it cannot run with --no-zenoh")
        return 2
    from guidance.service import GuidanceService

    service = GuidanceService(link, session, args.vehicle, airframe, args.params)
    signal.signal(signal.SIGTERM, lambda *_: setattr(service, "stop", True))
    signal.signal(signal.SIGINT, lambda *_: setattr(service, "stop", True))
    try:
        link.connect(args.connect_timeout)
        service.serve()
        return 0
    except LinkLost as exc:
        log.error("%s", exc)
        return 1
    finally:
        link.close()
        session.close()


def write_record(path: Path, args, params: dict, flight: PathFlight, rate: float) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = flight_document(flight, args.path, args.laps, rate, args.lockstep, params)
    path.write_text(json.dumps(doc, indent=2))


if __name__ == "__main__":
    sys.exit(main())
