"""``python -m autopilot``: a small PX4-compatible flight controller for the quadpath simulator."""

from __future__ import annotations

import argparse
import gc
import json
import logging
import signal
import sys
from pathlib import Path

from autopilot.flight_controller import FlightController
from autopilot.links import Link
from autopilot.params import GAINS_FILE, ParamStore, flight_params, load_gains
from autopilot.tlog import RecordingEndpoint, TelemetryLog
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, load_airframe
from quadpath_interfaces.bus import DEFAULT_ENDPOINT, DEFAULT_VEHICLE, open_session
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import COMP_AUTOPILOT, LOOPBACK, SPIN_US, UdpEndpoint, mavlink
from quadpath_interfaces.signing import read_key

log = logging.getLogger("autopilot")


def port_pair(text: str) -> tuple[int, int]:
    """'BIND:REMOTE' ports, both on 127.0.0.1."""
    try:
        bind, remote = (int(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected BIND:REMOTE ports, not {text!r}") from None
    return bind, remote


def param_assignment(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, not {text!r}")
    return name.strip(), float(value)


def open_endpoint(name: str, ports: tuple[int, int], system_id: int, tlog: Path | None = None) -> UdpEndpoint:
    """A link's socket: binds 127.0.0.1:BIND, sends to 127.0.0.1:REMOTE until a partner latches."""
    bind, remote = (LOOPBACK, ports[0]), (LOOPBACK, ports[1])
    if tlog is None:
        return UdpEndpoint(bind, remote, system_id, COMP_AUTOPILOT, name=name)
    return RecordingEndpoint(bind, remote, system_id, COMP_AUTOPILOT, name=name, tlog=TelemetryLog(tlog))


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m autopilot", description=__doc__)
    ap.add_argument("--sim-port", type=int, default=4560, help="simulator UDP port on 127.0.0.1")
    ap.add_argument("--gcs", type=port_pair, default=(18570, 14550), help="GCS link BIND:REMOTE (18570:14550)")
    ap.add_argument("--api", type=port_pair, default=(14580, 14540), help="API link BIND:REMOTE (14580:14540)")
    ap.add_argument("--endpoint", type=port_pair, action="append", default=[],
                    help="extra GCS-style link BIND:REMOTE (repeatable)")
    ap.add_argument("--gcs-streams", choices=("default", "heartbeat"), default="default",
                    help="telemetry on the GCS link: PX4's defaults, or HEARTBEAT only")
    ap.add_argument("--tlog", type=Path, metavar="FILE",
                    help="write a telemetry log (.tlog, both directions) of the GCS link here")
    ap.add_argument("--tlog-api", type=Path, metavar="FILE",
                    help="also a telemetry log of the API link (the guidance's setpoints and its telemetry)")
    ap.add_argument("--airframe", default=DEFAULT_AIRFRAME, help="airframe name or .toml file")
    ap.add_argument("--gains", default=str(GAINS_FILE), help="controller gains file (Table 3)")
    ap.add_argument("--home", type=Home.parse, default=Home(), help="lat,lon,alt of the local origin")
    ap.add_argument("--system-id", type=int, default=1)
    ap.add_argument("--param", type=param_assignment, action="append", default=[],
                    help="NAME=VALUE parameter at boot (repeatable)")
    ap.add_argument("--battery-charge", type=float, default=1.0, metavar="FRACTION",
                    help="charge of the battery at start, 0..1 (e.g. just above a failsafe threshold)")
    ap.add_argument("--lockstep-wait-client", type=float, default=0.0, metavar="S",
                    help="hold simulated time at 0 until a lockstep client registers (at most S wall s)")
    ap.add_argument("--end-with-client", action="store_true",
                    help="when the lockstep client leaves (its flight done), ask the simulator to end the run "
                         "after that tick (HIL_ACTUATOR_CONTROLS flag RUN_OVER): quadpath fly --finish hover")
    ap.add_argument("--lockstep-timeout", type=float, default=2.0, metavar="S",
                    help="wall seconds to wait for a lockstep answer before dropping the client")
    ap.add_argument("--ground-truth-hz", type=float, default=10.0,
                    help="rate to ask of the simulator's HIL_STATE_QUATERNION (0 = off)")
    ap.add_argument("--realtime-sim", action="store_true",
                    help="the simulator paces itself to the wall clock: silent for QP_SIM_LOSS_T, it is lost "
                         "(in lockstep, the default, simulated time just stands still)")
    ap.add_argument("--vehicle", default=DEFAULT_VEHICLE, help="name in the zenoh keys")
    ap.add_argument("--zenoh-connect", action="append", default=None, help="zenoh endpoint(s) to connect to")
    ap.add_argument("--no-zenoh", action="store_true")
    ap.add_argument("--spin-us", type=float, default=SPIN_US,
                    help="poll this long without sleeping for the next HIL or lockstep message (0: sleep)")
    ap.add_argument("--signing-key", type=Path, metavar="FILE",
                    help="MAVLink 2 signing key file (40 bytes, quadpath keygen); every link then enforces "
                         "it.  It need not exist: a first SETUP_SIGNING is kept there")
    ap.add_argument("--estimate-log", type=Path, metavar="FILE",
                    help="write the state estimate of every tick here (for the metrics' estimation error)")
    ap.add_argument("--summary", type=Path, metavar="FILE",
                    help="write the run summary (ticks, wall time per activity) here at exit")
    ap.add_argument("--log-level", default="INFO")
    args = ap.parse_args(argv)
    if not 1 <= args.system_id <= 254:
        ap.error("--system-id must be within 1..254")
    if not 0.0 <= args.battery_charge <= 1.0:
        ap.error("--battery-charge must be within 0..1")
    return args


def write_summary(path: Path, fc: FlightController) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    summary = {"ticks": fc.costs.ticks, "tick_costs": fc.costs.summary(),
               "lockstep": fc.lockstep_counts(),
               "duplicate_sensor_sets": fc.duplicate_sensor_sets,  # copies of a set already ticked: dropped
               "links": {ln.name: {"rx": ln.endpoint.rx_messages, "dropped": ln.endpoint.rx_dropped,
                                   "signing_rejected": dict(ln.endpoint.rx_rejected),
                                   "tx_datagrams": ln.endpoint.tx_messages} for ln in fc.links},
               "signing": fc.signing.active}
    summary["waits"] = fc.waiter.summary()  # how its lockstep waits went (spins, hits, sleeps)
    path.write_text(json.dumps(summary, indent=2))


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(asctime)s autopilot %(levelname)s %(message)s")
    try:
        airframe = load_airframe(args.airframe)
        signing_key = read_key(args.signing_key) if args.signing_key is not None else None
        params = ParamStore(load_gains(args.gains) + flight_params(airframe.hover_percent, args.system_id))
    except (ValueError, OSError) as exc:
        log.error("%s", exc)
        return 2
    for name, value in args.param:
        ok, reason = params.set(name, value)
        if not ok:
            log.error("--param %s: %s", name, reason)
            return 2
    try:
        hil = UdpEndpoint(None, (LOOPBACK, args.sim_port), args.system_id, COMP_AUTOPILOT, latch=False, name="hil")
        links = [Link("gcs", open_endpoint("gcs", args.gcs, args.system_id, args.tlog), "normal"),
                 Link("api", open_endpoint("api", args.api, args.system_id, args.tlog_api), "onboard")]
        if args.gcs_streams == "heartbeat":
            links[0].keep_only({mavlink.MAVLINK_MSG_ID_HEARTBEAT})
        for i, (bind, remote) in enumerate(args.endpoint):
            links.append(Link(f"extra{i}", open_endpoint(f"extra{i}", (bind, remote), args.system_id), "normal"))
    except OSError as exc:
        log.error("cannot open the MAVLink links: %s", exc)
        return 2
    session = None
    if not args.no_zenoh:
        session = open_session(connect=args.zenoh_connect or [DEFAULT_ENDPOINT])
    fc = FlightController(airframe, params, args.home, hil, links, args.system_id,
                          lockstep_wait_s=args.lockstep_wait_client, lockstep_timeout_s=args.lockstep_timeout,
                          ground_truth_hz=args.ground_truth_hz, session=session, vehicle=args.vehicle,
                          spin_s=args.spin_us * 1e-6, signing_key=signing_key, signing_key_file=args.signing_key,
                          realtime_sim=args.realtime_sim, battery_charge=args.battery_charge,
                          estimate_log=args.estimate_log, end_with_client=args.end_with_client)

    def stop(signum, _frame):
        log.info("signal %d: stopping", signum)
        fc.stop = True

    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    log.info("autopilot: sim 127.0.0.1:%d, links %s, signing %s", args.sim_port,
             ", ".join(f"{ln.name} {ln.endpoint.local_port}->{ln.endpoint.remote[1]}" for ln in links),
             "on" if fc.signing.active else "off")
    try:
        gc.freeze()  # what start-up built lives for the run: keep it out of every collection
        fc.run()
    finally:
        fc.signing.save_timestamp()
        if fc.estimate_log is not None:
            fc.estimate_log.close()
        if args.summary is not None:
            write_summary(args.summary, fc)
        for link in links:
            link.endpoint.close()
        hil.close()
        if session is not None:
            session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
