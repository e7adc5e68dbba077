"""``python -m guidance``: the offboard client (a companion computer) that flies a path with a path
follower over the autopilot's API link."""

from __future__ import annotations

import argparse
import gc
import json
import logging
import os
import signal
import sys
import time
from pathlib import Path

from guidance.flight_plan import (
    FINISH_LAND,
    FINISHES,
    START_GROUND,
    STARTS,
    PathFlight,
    Phase,
    Tolerances,
    flight_record,
)
from guidance.followers.base import FollowerError
from guidance.offboard import LinkLost, OffboardLink
from guidance.parameters import ParameterError, parse_assignment, read_params_file
from guidance.path_choice import build_course
from guidance.registry import RegistryError, follower_class
from guidance.watchdog import CallWatchdog
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, load_airframe
from quadpath_interfaces.bus import DEFAULT_ENDPOINT, DEFAULT_VEHICLE, guidance_status_key, open_session
from quadpath_interfaces.mavlink import CMD_LOCKSTEP_CLIENT, mavlink
from quadpath_interfaces.signing import load_key_file

log = logging.getLogger("guidance")
STATUS_EVERY_S = 0.1  # simulated s between guidance/status samples on zenoh


def assignment(text: str) -> tuple[str, str]:
    try:
        return parse_assignment(text)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m guidance", description=__doc__)
    ap.add_argument("--follower", default="nlgl", help="registered name or module:Class (quadpath list)")
    ap.add_argument("--path", default="helix", help="registered name, module:callable, or mission")
    ap.add_argument("--laps", type=float, default=2.0, help="laps of the path to fly (default 2)")
    ap.add_argument("--start", choices=STARTS, default=START_GROUND,
                    help="take off from the ground (default), or take over a vehicle the simulator placed "
                         "hovering at the path start (sitl --airborne)")
    ap.add_argument("--finish", choices=FINISHES, default=FINISH_LAND,
                    help="after the laps: land and disarm (default), or end the flight there, hovering "
                         "(with an autopilot started --end-with-client the run ends with it)")
    ap.add_argument("--rate-hz", type=float, help="follower rate (default: the follower's own, 50 or 250 Hz)")
    ap.add_argument("--params", type=Path, help="follower parameter file (TOML: top-level keys, or "
                                                "[common] and a table named after the follower)")
    ap.add_argument("--set", type=assignment, action="append", default=[], metavar="KEY=VALUE",
                    help="a follower parameter (repeatable; after --params)")
    ap.add_argument("--path-set", type=assignment, action="append", default=[], metavar="KEY=VALUE",
                    help="a path parameter (repeatable)")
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
    ap.add_argument("--follower-timeout", type=float, default=1.0,
                    help="wall s a follower call may take before it counts as hung")
    ap.add_argument("--max-sim-time", type=float, default=600.0, help="give up after this simulated time")
    ap.add_argument("--settle-distance-m", type=float, default=Tolerances.settle_distance_m,
                    help="before the path: how close to its start the vehicle must hover (default 0.05)")
    ap.add_argument("--settle-speed-mps", type=float, default=Tolerances.settle_speed_mps,
                    help="... and how slowly (default 0.05)")
    ap.add_argument("--answer-delay-ms", type=float, default=0.0,
                    help="wait this many wall ms before each answer (a slow companion: lockstep must not care)")
    ap.add_argument("--signing-key", type=Path, metavar="FILE",
                    help="sign with the MAVLink 2 key in FILE and accept only what is signed with it")
    ap.add_argument("--vehicle", default=DEFAULT_VEHICLE)
    ap.add_argument("--zenoh-connect", action="append", default=None)
    ap.add_argument("--no-zenoh", action="store_true")
    ap.add_argument("--log-level", default="INFO")
    args = ap.parse_args(argv)
    if args.laps <= 0:
        ap.error("--laps must be positive")
    if args.follower_timeout <= 0:
        ap.error("--follower-timeout must be positive")
    return args


def follower_settings(ref: str, params_file: Path | None, assignments: list, rate_hz: float | None) -> dict:
    """--params, then --set, then --rate-hz: the follower's given parameters (checked when it is built)."""
    given = read_params_file(params_file, follower_class(ref).name) if params_file else {}
    given.update(dict(assignments))
    if rate_hz:
        given["rate_hz"] = rate_hz
    return given


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s guidance %(levelname)s %(message)s")
    try:
        airframe = load_airframe(args.airframe)
        given = follower_settings(args.follower, args.params, args.set, args.rate_hz)
        cls = follower_class(args.follower)
        cls.resolve_params(given)  # refuse bad parameters before touching the vehicle
        link = OffboardLink(args.bind_port, args.autopilot_port, args.system_id, airframe=airframe,
                            signing_key=load_key_file(args.signing_key))
    except (ValueError, OSError) as exc:  # ParameterError and RegistryError are ValueErrors
        log.error("%s", exc)
        return 2
    session = None
    if not args.no_zenoh:
        session = open_session(connect=args.zenoh_connect or [DEFAULT_ENDPOINT])
    stopping: list = []

    def stop(signum, _frame):
        stopping.append(signum)
        link.stop_waiting = True  # a wait for the autopilot's next sample (it may be gone) ends now

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    if args.serve:
        return serve(args, link, session, airframe)
    try:
        return fly(args, link, session, cls, given, airframe, stopping)
    finally:
        link.close()
        if session is not None:
            session.close()
        if stopping:
            log.info("stopped by signal")


def fly(args, link: OffboardLink, session, cls, given: dict, airframe, stopping: list) -> int:
    status_pub = session.declare_publisher(guidance_status_key(args.vehicle)) if session is not None else None
    flight: PathFlight | None = None
    watchdog = None
    code = 1
    try:
        link.connect(args.connect_timeout)
        course = build_course(args.path, dict(args.path_set), args.laps, link)
        follower = build_follower(cls, args.follower, course, given, airframe)
        interval_us = int(round(1e6 / follower.rate_hz))
        link.configure_streams(interval_us)
        if args.lockstep:
            link.register_lockstep(interval_us)
        watchdog = CallWatchdog(args.follower_timeout, lambda what, s: abandon(args, link, flight, what, s))
        tolerances = Tolerances(settle_distance_m=args.settle_distance_m, settle_speed_mps=args.settle_speed_mps)
        flight = PathFlight(link, follower, args.laps, tolerances, watchdog=watchdog, start=args.start,
                            finish=args.finish)
        log.info("flying %s on the %s, %g laps from %s to %s, follower at %g Hz, %s", args.follower, args.path,
                 args.laps, args.start, args.finish, follower.rate_hz, "lockstep" if args.lockstep else "real time")
        next_status = 0.0
        costs = link.costs
        costs.restart()
        gc.freeze()  # what start-up built lives for the flight: keep it out of every collection
        while not flight.finished and not stopping:
            state = link.next_sample(args.sample_timeout)  # marks its waiting and reading
            if state.t > args.max_sim_time:
                flight.fail(state.t, f"simulated time limit {args.max_sim_time} s")
                break
            answer = flight.step(state)
            answer = flight.within_time_limit(state, answer, interval_us * 1e-6, args.max_sim_time)
            if args.answer_delay_ms > 0.0:
                time.sleep(args.answer_delay_ms * 1e-3)
            costs.mark("follow")
            link.reply(state, *answer)
            costs.mark("send")
            if status_pub is not None and state.t >= next_status:
                next_status = state.t + STATUS_EVERY_S
                publish_status(status_pub, state.t, flight)
                costs.mark("status")
            costs.tick()
        code = 0 if flight.phase == Phase.DONE and flight.failure is None else 1
    except (LinkLost, ValueError, FollowerError) as exc:
        log.error("%s", exc)
        code = 2 if isinstance(exc, (ParameterError, RegistryError)) else 1
    finally:
        if watchdog is not None:
            watchdog.close()
        if flight is not None and args.record:
            flight_record(flight, args.follower, args.path, flight.follower.rate_hz, args.lockstep,
                          link.costs.summary()).write(args.record)
    return code


def build_follower(cls, ref: str, course, given: dict, airframe):
    """The follower on its course; its own refusal or bug becomes one FollowerError line."""
    try:
        return cls(course, given, airframe)
    except (FollowerError, ParameterError):
        raise
    except Exception as exc:
        raise FollowerError(f"follower {ref} could not be built: {type(exc).__name__}: {exc}") from None


def publish_status(pub, t: float, flight) -> None:
    try:
        status = flight.follower.status().to_dict()
    except Exception:  # a plugin's status() must not end the flight; it only feeds the display
        status = {"gamma": None}
    pub.put(json.dumps({"t": t, "phase": flight.phase.value, **status}))


def abandon(args, link: OffboardLink, flight: PathFlight, what: str, seconds: float) -> None:
    """The watchdog's hand-over (from its thread, the main thread stuck in the follower): say why,
    leave lockstep so the autopilot's offboard-loss failsafe lands the vehicle, wait until it is down,
    write the record and end the process with status 1."""
    why = f"{what} hung: no return within {args.follower_timeout:g} s"
    log.error("follower fault: %s", why)
    flight.log.failure = f"{flight.phase.value}: {why}"
    try:
        texts = link.statustext_messages(mavlink.MAV_SEVERITY_CRITICAL, f"Guidance: {why}")
        link.endpoint.send_all(texts + [link.command_message(CMD_LOCKSTEP_CLIENT, 0)])
        link.lockstep = False
        wall_end = time.monotonic() + 10.0 * args.sample_timeout
        while time.monotonic() < wall_end:
            link.try_sample(args.sample_timeout)  # applies what the autopilot said, sample or not
            st = link.status
            if not st.armed and st.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND:
                break
        flight.phase = Phase.FAILED
        if args.record:
            flight_record(flight, args.follower, args.path, flight.follower.rate_hz, args.lockstep).write(args.record)
    except Exception:  # nothing may keep this process alive now
        log.exception("while abandoning the flight")
    finally:
        logging.shutdown()
        os._exit(1)


def serve(args, link, session, airframe) -> int:
    if session is None:
        log.error("--serve takes its runs over zenoh: it cannot run with --no-zenoh")
        return 2
    from guidance.service import GuidanceService

    service = GuidanceService(link, session, args.vehicle, airframe, args.follower_timeout)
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


if __name__ == "__main__":
    sys.exit(main())
