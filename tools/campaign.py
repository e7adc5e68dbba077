"""A campaign: many runs on one running stack (sitl + autopilot + ``guidance --serve``).

For each run, with simulated time paused: reset the vehicle through ``quadpath/<vehicle>/sim/reset``
(airborne, zero rates, motors at hover, a fresh truth log, the run's wind), give the guidance its run
on ``quadpath/<vehicle>/guidance/run``, then ``resume`` for exactly the run's length.  The guidance
re-initialises the autopilot through MAVLink at the run's first tick (disarm, arm: integrators reset;
OFFBOARD).  Runs are as deterministic as separate flights, without starting any process again.

Simulated time runs on from run to run on a stack, so each run is read back on its own clock
(``on_run_clock``: t = 0 at its reset, in whole µs): the same run gives the same numbers to the last
bit whichever stack flies it and whatever flew there before.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from guidance.paths import Helix
from guidance.registry import build_course
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME
from quadpath_interfaces.bus import (
    guidance_run_key,
    guidance_status_key,
    open_session,
    query_json,
    sim_key,
)
from quadpath_interfaces.flight_record import FlightRecord
from quadpath_interfaces.truth import TruthLog
from tools.flight import estimate_params
from tools.launch import Stack
from tools.metrics import Track

if TYPE_CHECKING:
    from typing_extensions import Self

log = logging.getLogger(__name__)

TRUTH_STREAM_EVERY = 25  # HIL steps between truth samples on zenoh during a campaign
RUN_MARGIN_S = 0.1  # simulated time after a run's end: its record is written, then the pause
HELIX_LAPS = 3  # path length the campaigns use (runs never fly more than this)


def helix_description(laps: float = HELIX_LAPS) -> dict:
    """The survey's helix as a course of ``laps`` turns (its spec: the guidance and the metrics rebuild it)."""
    return Helix().for_laps(laps).describe()


@dataclass
class RunSpec:
    """One run: a follower from an initial state (NED position, yaw) for ``duration_s``."""

    name: str
    follower: str
    position_ned: tuple[float, float, float]
    yaw_deg: float
    duration_s: float
    params: dict = field(default_factory=dict)
    wind: dict | None = None  # {"model": "paper", "seed": 7}
    rate_hz: float | None = None
    path: dict = field(default_factory=helix_description)


def _us(t: float) -> int:
    """Simulated time (s, from whole µs: HIL time_usec) back to its µs."""
    return round(t * 1e6)


def on_run_clock(truth: TruthLog, record: FlightRecord) -> tuple[TruthLog, FlightRecord]:
    """The run's truth log and record with every time from the run's reset (``start_time_s``)."""
    start_us = _us(truth.header.get("start_time_s", 0.0))
    data = truth.data.copy()
    t_col = truth.header["columns"].index("t")
    data[:, t_col] = (np.rint(data[:, t_col] * 1e6) - start_us) * 1e-6
    header = {**truth.header, "start_time_s": 0.0, "stack_start_time_s": truth.header.get("start_time_s", 0.0)}
    rebase = lambda t: (_us(t) - start_us) * 1e-6
    record = replace(record, events={k: rebase(v) for k, v in record.events.items()},
                     lap_times=[rebase(v) for v in record.lap_times])
    return TruthLog(header, data), record


def truth_digest(truth: TruthLog) -> str:
    """SHA-256 of a run's truth rows (on its own clock): equal digests, bit-identical flights."""
    return hashlib.sha256(np.ascontiguousarray(truth.data, dtype="<f8").tobytes()).hexdigest()


@dataclass
class RunResult:
    spec: RunSpec
    run_dir: Path
    record: FlightRecord
    truth: TruthLog
    track: Track | None

    @property
    def ok(self) -> bool:
        return self.track is not None and self.record.ok

    @property
    def t0(self) -> float:
        started = self.record.follow_started
        return self.truth.header.get("start_time_s", 0.0) if started is None else started


class CampaignStack:
    """A stack kept up for a whole campaign.  Use as a context manager."""

    def __init__(self, root: Path, airframe: str = DEFAULT_AIRFRAME, latency_ms: float = 0.0,
                 log_level: str = "WARNING", sensors: str = "ideal", vehicle: str = "quad"):
        """``vehicle`` names the stack on zenoh (``quadpath/<vehicle>/...``): campaign workers give each
        stack its own, so stacks never answer one another's queries even on one zenoh bus."""
        self.root = Path(root)
        self.airframe = airframe
        self.sensors = sensors  # the sensor profile of every run (sitl --sensors)
        self.latency_ms = latency_ms
        self.stack = Stack(self.root / "stack", vehicle=vehicle, log_level=log_level)
        self.session = None
        self.vehicle = self.stack.vehicle

    def __enter__(self) -> Self:
        s = self.stack
        try:
            # the truth log has every step; its zenoh stream, which no campaign reads, only 10 Hz
            s.start_sitl("--spawn", "0,0,0", "--airframe", self.airframe, "--truth-every", str(TRUTH_STREAM_EVERY),
                         "--sensors", self.sensors)
            s.start_autopilot("--airframe", self.airframe, "--lockstep-wait-client", "60",
                              "--param", f"QP_LINK_LAT_MS={self.latency_ms}", "--gcs-streams", "heartbeat",
                              *estimate_params("truth", self.sensors))
            s.start_guidance("--serve", "--airframe", self.airframe)
            self.session = open_session(connect=[s.ports.zenoh_endpoint])
            self._wait_for_guidance()
            self._sim("pause")
            self._wait_paused(30.0)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        if self.session is not None:
            with contextlib.suppress(Exception):  # closing late must never hide the real error
                self.session.close()
            self.session = None
        self.stack.stop_all()

    # --- plumbing -------------------------------------------------------------------------------
    def _sim(self, op: str, payload: dict | None = None) -> dict:
        answer = query_json(self.session, sim_key(self.vehicle, op), payload, timeout_s=10.0)
        if not answer.get("ok"):
            raise RuntimeError(f"sim/{op}: {answer.get('error')}")
        return answer

    def _check_alive(self) -> None:
        for name, proc in self.stack.processes.items():
            if not proc.running():
                raise RuntimeError(f"{name} stopped (exit {proc.popen.returncode}):\n{proc.tail()}")

    def _wait_for_guidance(self, timeout_s: float = 60.0) -> None:
        seen = []
        sub = self.session.declare_subscriber(guidance_status_key(self.vehicle), lambda s: seen.append(1))
        deadline = time.monotonic() + timeout_s
        try:
            while not seen:
                self._check_alive()
                if time.monotonic() > deadline:
                    raise TimeoutError("the guidance service did not come up")
                time.sleep(0.05)
        finally:
            sub.undeclare()

    def _wait_paused(self, wall_timeout_s: float) -> dict:
        deadline = time.monotonic() + wall_timeout_s
        while True:
            status = self._sim("status")
            if status["paused"]:
                return status
            self._check_alive()
            if time.monotonic() > deadline:
                raise TimeoutError(f"the simulation did not pause (t = {status['t']:.1f} s)")
            time.sleep(0.05)

    # --- one run --------------------------------------------------------------------------------
    def run(self, spec: RunSpec, run_dir: Path, wall_timeout_s: float | None = None) -> RunResult:
        run_dir = Path(run_dir)
        run_dir.mkdir(parents=True, exist_ok=True)
        truth_path, record_path = run_dir / "truth.bin", run_dir / "guidance.json"
        record_path.unlink(missing_ok=True)
        self._wait_paused(30.0)
        self._sim("reset", {"position_ned": list(spec.position_ned), "yaw_deg": spec.yaw_deg, "airborne": True,
                            "log": str(truth_path), "wind": spec.wind or {"model": "none"},
                            # each run's sensor noise from its own seed, whichever runs came before
                            "sensors": {"seed": int((spec.wind or {}).get("seed", 0))}})
        answer = query_json(self.session, guidance_run_key(self.vehicle), {
            "follower": spec.follower, "params": spec.params, "rate_hz": spec.rate_hz, "path": spec.path,
            "duration_s": spec.duration_s, "record": str(record_path)}, timeout_s=10.0)
        if not answer.get("ok"):
            raise RuntimeError(f"guidance refused the run {spec.name}: {answer.get('error')}")
        self._sim("resume", {"for_s": spec.duration_s + RUN_MARGIN_S})
        self._wait_paused(wall_timeout_s or 60.0 + 2.0 * spec.duration_s)
        deadline = time.monotonic() + 10.0
        while not record_path.exists():
            self._check_alive()
            if time.monotonic() > deadline:
                raise TimeoutError(f"run {spec.name}: no flight record")
            time.sleep(0.02)
        self._sim("reset", {"position_ned": [0.0, 0.0, 0.0], "log": ""})  # close this run's truth log
        truth, record = on_run_clock(TruthLog.read(truth_path), FlightRecord.read(record_path))
        track = None
        if record.follow_started is not None:
            t0 = record.follow_started
            track = Track(truth, build_course(record.path_spec), t0, t0 + spec.duration_s)
        (run_dir / "spec.json").write_text(json.dumps(spec.__dict__, indent=2, default=list))
        return RunResult(spec, run_dir, record, truth, track)
