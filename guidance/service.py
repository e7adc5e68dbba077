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
from pathlib import Path

from guidance.flight_plan import AirborneRun, flight_document
from guidance.followers import follower_params, make_follower
from guidance.paths import path_from_description
from quadpath_interfaces.bus import guidance_run_key, guidance_status_key, reply_json
from quadpath_interfaces.records import PositionYaw

log = logging.getLogger(__name__)


class GuidanceService:
    def __init__(self, link, session, vehicle: str, airframe, params_file):
        self.link = link
        self.airframe = airframe
        self.params_file = params_file
        self.queryable = session.declare_queryable(guidance_run_key(vehicle))
        self.status_pub = session.declare_publisher(guidance_status_key(vehicle))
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
                messages, setpoint = self.run.step(state)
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
                extra = self.run.follower.status() if self.run is not None else {}
                phase = self.run.phase.value if self.run is not None else "idle"
                self.status_pub.put(json.dumps({"t": state.t, "phase": phase, **extra}))
        if self.run is not None and self._run_doc is not None:
            self._write_record()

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
        name = request["follower"]
        params = follower_params(name, self.params_file, request.get("params"))
        path = path_from_description(request["path"])
        follower = make_follower(name, path, params, self.airframe)
        rate = float(request.get("rate_hz") or params.get("rate_hz") or follower.default_rate_hz)
        duration = float(request["duration_s"])
        self.link.register_lockstep(int(round(1e6 / rate)))  # this run's sample interval
        self.run = AirborneRun(self.link, follower, duration, path.lap_gamma)
        self._hold = None
        self._run_doc = {"record": request.get("record"), "params": params, "rate": rate,
                         "path_name": path.name}
        log.info("run: %s at %g Hz for %g s", name, rate, duration)
        return {"follower": name, "rate_hz": rate, "duration_s": duration}

    def _write_record(self) -> None:
        doc, self._run_doc = self._run_doc, None
        if doc.get("record"):
            out = flight_document(self.run, doc["path_name"], None, doc["rate"], True, doc["params"])
            path = Path(doc["record"])
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            tmp.write_text(json.dumps(out, indent=2))
            tmp.replace(path)  # the campaign waits for the file: it appears whole
