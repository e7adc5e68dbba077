"""A running stack over zenoh (DESIGN §7): the truth stream and the two status topics, decoded and
handed to callbacks.  Only listens: nothing is ever put or queried, so it cannot change a flight.

zenoh calls back on its own threads; ``BusRecording`` serialises them onto one FlightScene and sink."""

from __future__ import annotations

import contextlib
import json
import logging
import threading
from collections.abc import Callable

from quadpath_interfaces.bus import autopilot_status_key, guidance_status_key, open_session, truth_key
from quadpath_interfaces.truth import decode_truth_batch
from tools.recording.messages import FlightScene, Message

log = logging.getLogger(__name__)


class BusSource:
    """Subscribes to what it has a callback for: ``on_truth(rows)`` (an (n, COLUMNS) array per batch),
    ``on_guidance(status)``, ``on_autopilot(status)`` (the JSON dictionaries as published)."""

    def __init__(self, endpoint: str, vehicle: str, on_truth: Callable | None = None,
                 on_guidance: Callable | None = None, on_autopilot: Callable | None = None):
        self.session = open_session(connect=[endpoint])
        self.truth_batches = 0
        self._subs = []
        if on_truth is not None:
            self._subs.append(self.session.declare_subscriber(truth_key(vehicle), self._truth(on_truth)))
        if on_guidance is not None:
            self._subs.append(self.session.declare_subscriber(guidance_status_key(vehicle), _status(on_guidance)))
        if on_autopilot is not None:
            self._subs.append(self.session.declare_subscriber(autopilot_status_key(vehicle), _status(on_autopilot)))

    def _truth(self, handler):
        def receive(sample):
            try:
                rows = decode_truth_batch(sample.payload.to_bytes())
            except ValueError:
                return
            self.truth_batches += 1
            handler(rows)
        return receive

    def close(self) -> None:
        with contextlib.suppress(Exception):  # closing late (the stack already gone) must not fail a run
            for sub in self._subs:
                sub.undeclare()
            self.session.close()


def _status(handler):
    def receive(sample):
        try:
            status = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if isinstance(status, dict):
            handler(status)
    return receive


class BusRecording:
    """A running stack's truth and statuses through a FlightScene into ``sink`` (anything with
    ``write(Message)``: the MCAP file, the live view), from the moment it attaches."""

    def __init__(self, sink, endpoint: str, vehicle: str, course=None, truth: bool = True, every_row: bool = True):
        self.sink = sink
        self.scene = FlightScene(course, every_row=every_row)
        self.truth_rows = 0
        self.statuses = 0
        self.first_t = self.last_t = None  # simulated s of the first and last truth row received
        self._lock = threading.Lock()
        self._path_sent = False
        self.source = BusSource(endpoint, vehicle, on_truth=self._on_truth if truth else None,
                                on_guidance=self._on_guidance, on_autopilot=self._on_autopilot)

    def _emit(self, messages: list[Message]) -> None:
        for message in messages:
            self.sink.write(message)

    def _on_truth(self, rows) -> None:
        with self._lock:
            if not self._path_sent and len(rows):
                self._path_sent = True  # the path once, stamped with the first truth time seen
                self._emit(self.scene.path_messages(float(rows[0][0])))
            if getattr(self.sink, "idle", False):  # a live view nobody watches: its CPU is the stack's
                return
            for row in rows.tolist():
                self._emit(self.scene.truth_messages(row))
            self.truth_rows += len(rows)
            if self.first_t is None:
                self.first_t = float(rows[0][0])
            self.last_t = float(rows[-1][0])

    def _on_guidance(self, status: dict) -> None:
        with self._lock:
            self.statuses += 1
            self._emit(self.scene.guidance_status(status))

    def _on_autopilot(self, status: dict) -> None:
        with self._lock:
            self.statuses += 1
            self._emit(self.scene.autopilot_status(status))

    def close(self) -> None:
        self.source.close()
        with self._lock:  # a callback under way finishes before the sink closes
            pass


class StatusCapture:
    """Keeps the two status topics of a flight in memory, for a recording made from the run folder
    afterwards (the run folder has every truth row and the GCS link's frames, but no status)."""

    def __init__(self, endpoint: str, vehicle: str):
        self.guidance: list[dict] = []
        self.autopilot: list[dict] = []
        self.source = BusSource(endpoint, vehicle, on_guidance=self.guidance.append, on_autopilot=self.autopilot.append)

    def poll(self) -> None:  # the flight loop's watcher interface (tools.flight.fly)
        pass

    def close(self) -> None:
        self.source.close()
