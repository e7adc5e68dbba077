"""The guidance as a service for campaigns: one process, one MAVLink connection, many runs.

``python -m guidance --serve`` connects to the autopilot, registers as its lockstep client and then
holds the vehicle where it is until a run arrives on ``quadpath/<vehicle>/guidance/run``:

    {"follower": "nlgl", "params": {...}, "rate_hz": 50, "path": {...describe()...},
     "duration_s": 45, "record": "/path/to/guidance.json"}

The campaign tool asks for a run while the simulation is paused (after resetting the vehicle), then
resumes it; the run takes the vehicle over at the first sample (``AirborneRun``) and writes its
record when its time is up.  Between runs the vehicle holds its position, the link stays up.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

from guidance.flight_plan import AirborneRun, flight_record
from guidance.paths import path_from_description
from guidance.registry import follower_class
from guidance.watchdog import CallWatchdog
from quadpath_interfaces.bus import guidance_run_key, guidance_status_key, reply_json
from quadpath_interfaces.records import PositionYaw

log = logging.getLogger(__name__)


class GuidanceService:
    def __init__(self, link, session, vehicle: str, airframe, follower_timeout_s: float = 1.0):
        self.link = link
        self.airframe = airframe
        self.queryable = session.declare_queryable(guidance_run_key(vehicle))
        self.status_pub = session.declare_publisher(guidance_status_key(vehicle))
        self.watchdog = CallWatchdog(follower_timeout_s, self._hung)
        self.run: AirborneRun | None = None
        self._run_doc: dict | None = None
        self._hold: PositionYaw | None = None
        self._next_status = 0.0
        self.stop = False

    def serve(self, idle_rate_hz: float = 50.0) -> None:
        self.link.configure_streams(int(1e6 / idle_rate_hz))
        self.link.register_lockstep(int(1e6 / idle_rate_hz))
        log.info("guidance serving runs")
        while not self.stop:
            self._take_requests()
            state = self.link.try_sample(0.05)
            if state is None:
                continue
            if self.run is not None:
                answer = self.run.step(state)
                messages, setpoint = answer.messages, answer.setpoint
                if self.run.finished and self._run_doc is not None:
                    self._write_record()
            else:
                messages = []
                if self._hold is None:
                    self._hold = PositionYaw(state.x, state.y, state.z, state.psi)
                setpoint = self._hold
            self.link.answer(state, messages, setpoint)
            if state.t >= self._next_status:
                self._next_status = state.t + 0.1
                self._publish_status(state.t)
        if self.run is not None and self._run_doc is not None:
            self._write_record()
        self.watchdog.close()

    def _publish_status(self, t: float) -> None:
        extra, phase = {}, "idle"
        if self.run is not None:
            phase = self.run.phase.value
            try:
                extra = self.run.follower.status().to_dict()
            except Exception:  # a plugin's status() feeds the display only
                extra = {}
        self.status_pub.put(json.dumps({"t": t, "phase": phase, **extra}))

    def _take_requests(self) -> None:
        while (query := self.queryable.try_recv()) is not None:
            try:
                request = json.loads(query.payload.to_bytes()) if query.payload is not None else {}
                reply_json(query, {"ok": True, **self._start(request)})
            except Exception as exc:  # a bad request is answered, the service keeps going
                log.warning("run refused: %s", exc)
                reply_json(query, {"ok": False, "error": f"{type(exc).__name__}: {exc}"})

    def _start(self, request: dict) -> dict:
        if self.run is not None and self._run_doc is not None:
            self._write_record()  # the previous run was cut short by the campaign
        ref = request["follower"]
        given = dict(request.get("params") or {})
        if request.get("rate_hz"):
            given["rate_hz"] = float(request["rate_hz"])
        path = path_from_description(request["path"])
        follower = follower_class(ref)(path, given, self.airframe)
        duration = float(request["duration_s"])
        self.link.register_lockstep(int(round(1e6 / follower.rate_hz)))  # this run's sample interval
        self.run = AirborneRun(self.link, follower, duration, self.watchdog)
        self._hold = None
        self._run_doc = {"record": request.get("record"), "follower": ref, "path": request.get("path_ref")
                         or path.spec().name}
        log.info("run: %s at %g Hz for %g s", ref, follower.rate_hz, duration)
        return {"follower": ref, "rate_hz": follower.rate_hz, "duration_s": duration}

    def _write_record(self) -> None:
        doc, self._run_doc = self._run_doc, None
        if doc.get("record"):
            record = flight_record(self.run, doc["follower"], doc["path"], self.run.follower.rate_hz, True)
            record.write(Path(doc["record"]))  # atomic: the campaign waits for the file

    def _hung(self, what: str, seconds: float) -> None:
        """A run's follower never returned: record why and end the service (the campaign replaces
        the stack, whose autopilot drops the silent client and fails safe)."""
        if self.run is not None and self._run_doc is not None:
            self.run.log.failure = f"{what} hung: no return within {self.watchdog.timeout_s:g} s"
            try:
                self._write_record()
            except Exception:
                log.exception("writing the hung run's record")
        logging.shutdown()
        os._exit(1)
