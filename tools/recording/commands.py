"""``quadpath record`` and ``quadpath watch``: attach to a running stack over zenoh (explicit
endpoint, no scouting) and record it to an MCAP file or serve it live to Foxglove."""

from __future__ import annotations

import logging
import signal
import sys
import time

from guidance.registry import build_path
from quadpath_interfaces.bus import check_loopback
from tools.recording.bus_source import BusRecording
from tools.recording.mcap_file import McapFile

log = logging.getLogger(__name__)

POLL_S = 0.1


def add_attach_arguments(p, course: bool = True) -> None:
    p.add_argument("--vehicle", default="quad", help="the vehicle's name in the zenoh keys (default quad)")
    p.add_argument("--zenoh", default="tcp/127.0.0.1:7447", metavar="ENDPOINT",
                   help="the stack's zenoh endpoint (default tcp/127.0.0.1:7447)")
    if course:
        p.add_argument("--path", metavar="REF", help="draw this path (and measure the distance to it), e.g. helix")
        p.add_argument("--laps", type=float, default=2.0, help="laps of --path to draw (default 2)")


def attached_course(args):
    return build_path(args.path, {}).for_laps(args.laps) if getattr(args, "path", None) else None


def _attach(args, prog: str):
    """(the bus endpoint, the course or None) the command attaches to, or None after saying what is wrong."""
    try:
        return check_loopback(args.zenoh), attached_course(args)
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return None


def _until_stopped(done) -> None:
    """Sleep until ``done()``, Ctrl-C or SIGTERM."""
    stopping = []
    signal.signal(signal.SIGTERM, lambda *_: stopping.append(1))
    try:
        while not stopping and not done():
            time.sleep(POLL_S)
    except KeyboardInterrupt:
        pass


def cmd_record(args) -> int:
    if (attached := _attach(args, "quadpath record")) is None:
        return 2
    if args.duration is not None and args.duration <= 0:
        print("quadpath record: error: --duration must be positive", file=sys.stderr)
        return 2
    endpoint, course = attached
    sink = McapFile(args.file, {"vehicle": args.vehicle, "zenoh": endpoint})
    recording = BusRecording(sink, endpoint, args.vehicle, course)
    wall_end = None if args.wall_timeout is None else time.monotonic() + args.wall_timeout
    print(f"quadpath record: {args.vehicle} on {endpoint} -> {args.file}; Ctrl-C stops", file=sys.stderr, flush=True)

    def done() -> bool:
        recorded = recording.last_t - recording.first_t if recording.first_t is not None else 0.0
        return (args.duration is not None and recorded >= args.duration) or \
            (wall_end is not None and time.monotonic() > wall_end)

    try:
        _until_stopped(done)
    finally:
        recording.close()
        sink.close()
    span = "" if recording.first_t is None else f", t = {recording.first_t:.2f} .. {recording.last_t:.2f} s"
    print(f"quadpath record: {recording.truth_rows} truth rows, {recording.statuses} statuses, "
          f"{sink.messages} messages{span} -> {args.file}")
    return 0 if recording.truth_rows else 1


def cmd_watch(args) -> int:
    if (attached := _attach(args, "quadpath watch")) is None:
        return 2
    endpoint, course = attached
    from tools.recording.live_view import LiveView  # foxglove-sdk, only for a live view

    view = LiveView(args.port)
    recording = BusRecording(view, endpoint, args.vehicle, course, every_row=False)
    print(f"quadpath watch: {args.vehicle} on {endpoint}; Foxglove: open connection ws://127.0.0.1:{view.port}; "
          "Ctrl-C stops", file=sys.stderr, flush=True)
    try:
        _until_stopped(lambda: False)
    finally:
        recording.close()
        view.close()
    print(f"quadpath watch: {recording.truth_rows} truth rows served")
    return 0


class Attachments:
    """``quadpath up --record FILE --watch PORT``: a recording and a live view of the stack it started."""

    def __init__(self, record, watch_port, endpoint: str, vehicle: str, course=None):
        self.parts = []
        if record is not None:
            self.sink = McapFile(record, {"vehicle": vehicle, "zenoh": endpoint})
            self.parts += [BusRecording(self.sink, endpoint, vehicle, course), self.sink]
        if watch_port is not None:
            from tools.recording.live_view import LiveViewWatcher

            self.view = LiveViewWatcher(watch_port, endpoint, vehicle, course)
            self.parts.append(self.view)

    def close(self) -> None:
        for part in self.parts:  # the recording first, then its file
            part.close()
