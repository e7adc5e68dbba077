"""quadpath's pytest plugin: the ``quadpath_stack`` fixture, a simulator and an autopilot for your tests.

Installed with quadpath (entry point group ``pytest11``, name ``quadpath``), so any ``test_*.py`` can
ask for it — no conftest, no import::

    from guidance.api import LockstepClient, build_path

    def test_my_follower_flies_the_line(quadpath_stack):
        stack = quadpath_stack(wind="none", seed=0)          # sitl + autopilot on free ports, lockstep
        with LockstepClient(stack.api_url) as client:
            record = client.fly(my_step, build_path("line"), laps=1)
        stack.wait_disarmed(timeout_sim_s=10)
        m = stack.metrics(record)                             # the dictionary `quadpath fly` prints
        assert m["completed"] and m["max_distance_m"] < 0.5

The factory
-----------
``quadpath_stack(airframe="table5", wind="none", seed=0, spawn=(0, 0, 0), spawn_yaw_deg=0.0,
airborne=False, lockstep=True, speed=1.0, latency_ms=0.0, params=None, battery_charge=1.0, gcs_streams="default",
wait_client_s=60.0, max_sim_time_s=None, truth_every=5, wall_factor=None, signing_key=None,
sensors="ideal", estimator="truth", run_dir=None)`` starts ``python -m sitl`` and ``python -m autopilot``
on free 127.0.0.1 ports (``tools.launch.Stack``) and returns a ``StackHandle``.

* ``spawn`` is north, east, down in metres (MAVLink NED) and ``spawn_yaw_deg`` the NED yaw: put the
  vehicle on the ground below your path's start, facing along it.  ``airborne=True``: the vehicle
  starts hovering there instead (``down`` < 0, motors at hover speed, disarmed), as the paper's
  simulations start at the path's start; fly it with ``client.fly(..., start="hover")``, which arms it
  in the air at the first sample and skips the take-off (about 20 simulated seconds less).  Only on
  ``estimator="truth"``: the EKF needs the ground start to converge.
* ``lockstep=True`` (default): simulated time waits for every answer of a lockstep client, and the
  autopilot holds it at 0 for up to ``wait_client_s`` wall seconds until one registers (your
  ``LockstepClient``; README, *Lockstep offboard clients*).  ``lockstep=False``: real time × ``speed``,
  for tools that do not answer samples (MAVSDK, pymavlink, QGroundControl).
* ``latency_ms``: the lockstep link latency (autopilot parameter ``QP_LINK_LAT_MS``); ``params``: other
  autopilot parameters at boot, ``{"COM_OF_LOSS_T": 2.0}``; ``battery_charge``: the pack's charge at
  start, 0..1 (just above ``BAT_CRIT_THR``, say, to meet the battery failsafe within seconds).
* ``sensors``: the simulator's sensor profile (``ideal``, ``px4-sitl`` or a ``.toml`` file: README,
  *Realistic sensing*), its noise seeded from ``seed``; ``estimator``: what the autopilot flies on,
  ``truth`` (ground truth) or ``ekf`` (its EKF on those sensors), set up as ``quadpath fly`` does
  (``tools.flight.estimate_params``: the profile's GPS delay and declination for the EKF).
* ``signing_key``: a MAVLink 2 signing key file for the autopilot (``--signing-key``; it need not
  exist yet); pass the same file to ``LockstepClient(..., signing_key=FILE)`` or sign your pymavlink
  connection with ``quadpath_interfaces.signing.setup_pymavlink_signing``.
* ``truth_every``: publish ground truth on zenoh every N HIL steps (4 ms each); the truth *log* always
  holds every step.  ``wall_factor``: wall seconds allowed per simulated second of a wait (default 10
  in lockstep, 3/speed in real time) on top of 60 s — so a wait can never hang a test.

Several calls in one test start several stacks, each in its own run folder.  Everything a factory
started is stopped when the test ends, passed or failed: SIGTERM, a bounded wait, SIGKILL, by PID.

The handle
----------
* Connections, for your own tools (the fixture itself never touches a MAVLink port): ``api_url`` /
  ``gcs_url`` (MAVSDK and ``LockstepClient``: ``udpin://127.0.0.1:PORT``), ``api_pymavlink`` /
  ``gcs_pymavlink`` (pymavlink's ``udpin:127.0.0.1:PORT``), ``api_port`` / ``gcs_port``; ``ports``
  (``tools.launch.StackPorts``), ``zenoh_endpoint`` and ``vehicle`` for the zenoh keys (DESIGN §7).
* ``tolerances``: the settle at the path's start that this stack's wind and estimator allow (a
  ``guidance.api.Tolerances``, what ``quadpath fly`` uses): ``client.fly(step, path,
  tolerances=stack.tolerances)``.  The calm-air 5 cm / 5 cm/s default is never met on the EKF
  (an accelerometer bias holds the hover a few cm off) or in a mean wind.
* Waits in simulated seconds, ArduPilot-autotest style, read from zenoh (``quadpath/<vehicle>/truth``
  for time and position, ``quadpath/<vehicle>/autopilot/status`` for mode, armed, landed):
  ``wait_sim(seconds)``, ``wait_altitude(lo, hi, timeout_sim_s)`` (metres up, from ground truth),
  ``wait_mode("OFFBOARD" | "AUTO.LOITER" | "AUTO.LAND" | …, timeout_sim_s)``,
  ``wait_armed(timeout_sim_s)``, ``wait_disarmed(timeout_sim_s)``, ``wait_landed(timeout_sim_s)``
  and ``wait_until(predicate, timeout_sim_s, what)``.  Each returns what it saw, or raises
  ``StackTimeout`` (an AssertionError) with the last truth and status; a wait also fails at once if
  the simulator or the autopilot stops.  The simulated clock starts at the first truth sample the
  wait sees (in lockstep, once your client has registered).
* ``truth`` (the latest ground-truth sample: ``t``, ``position_ned``, ``velocity_ned``, ``euler_ned``,
  ``armed``, ``on_ground``, …, or None), ``sim_time``, ``status`` (the latest autopilot status:
  ``mode``, ``armed``, ``landed_state``, ``failsafe``, …, or None), ``altitude``.
* ``run_dir``: this stack's folder under the test's ``tmp_path`` (``sitl.log``, ``autopilot.log``,
  ``truth.bin``, ``gcs.tlog``, the flight record and metrics); ``truth_log()`` reads the truth log as
  written so far (``quadpath_interfaces.truth.TruthLog``: ``log["down"]`` …); ``tail(name)`` the end
  of a process's log; ``pids``; ``stop()`` stops everything now (the truth log is then complete).
* ``metrics(record)``: the metrics dictionary ``quadpath fly`` gives (``tools.metrics.flight_metrics``)
  for a ``FlightRecord`` (``LockstepClient.fly``'s result), from the truth log.  It writes the record
  to ``run_dir/guidance.json`` and first lets the simulator run 1.5 s past the record's last event,
  so the log holds the whole flight (``stop_sim=True``: stop the simulator instead, which also gives
  the run summary: ``realtime_factor``).
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

#: simulated seconds past a record's last event before its truth log is read (the writer flushes every 1 s)
FLUSH_MARGIN_S = 1.5


class StackTimeout(AssertionError):
    """A wait on the stack did not see its condition in time (simulated, or the wall-clock bound)."""


class StackHandle:
    """One running sitl + autopilot (module docstring)."""

    def __init__(self, stack, session, lockstep: bool, speed: float, seed: int, wall_factor: float,
                 tolerances=None):
        self._stack = stack
        self._session = session
        self.lockstep = lockstep
        self.speed = speed
        self.seed = seed
        self.wall_factor = wall_factor
        #: the settle before the path that this stack's wind and estimator can meet (tools.flight.settle_tolerances):
        #: ``LockstepClient.fly(..., tolerances=stack.tolerances)``
        self.tolerances = tolerances
        self._started_wall = time.perf_counter()
        self._cond = threading.Condition()
        self._truth_raw: bytes | None = None
        self._truth: dict | None = None
        self._status_raw: bytes | None = None
        self._status: dict | None = None
        self._subs = []
        self._closed = False
        if session is not None:
            from quadpath_interfaces.bus import autopilot_status_key, truth_key

            self._subs = [session.declare_subscriber(truth_key(stack.vehicle), self._on_truth),
                          session.declare_subscriber(autopilot_status_key(stack.vehicle), self._on_status)]

    # --- zenoh callbacks (its threads): keep the bytes, decode on demand ------------------------
    def _on_truth(self, sample) -> None:
        raw = sample.payload.to_bytes()
        with self._cond:
            self._truth_raw, self._truth = raw, None
            self._cond.notify_all()

    def _on_status(self, sample) -> None:
        raw = sample.payload.to_bytes()
        with self._cond:
            self._status_raw, self._status = raw, None
            self._cond.notify_all()

    # --- where to connect -----------------------------------------------------------------------
    @property
    def ports(self):
        return self._stack.ports

    @property
    def vehicle(self) -> str:
        return self._stack.vehicle

    @property
    def run_dir(self) -> Path:
        return self._stack.run_dir

    @property
    def zenoh_endpoint(self) -> str:
        return self.ports.zenoh_endpoint

    @property
    def api_port(self) -> int:
        """Where the autopilot's API link sends (MAVSDK, pymavlink, LockstepClient listen here)."""
        return self.ports.api_remote

    @property
    def gcs_port(self) -> int:
        """Where the autopilot's GCS link sends (QGroundControl, MAVProxy listen here)."""
        return self.ports.gcs_remote

    @property
    def api_url(self) -> str:
        return f"udpin://127.0.0.1:{self.api_port}"

    @property
    def gcs_url(self) -> str:
        return f"udpin://127.0.0.1:{self.gcs_port}"

    @property
    def api_pymavlink(self) -> str:
        return f"udpin:127.0.0.1:{self.api_port}"

    @property
    def gcs_pymavlink(self) -> str:
        return f"udpin:127.0.0.1:{self.gcs_port}"

    @property
    def pids(self) -> dict[str, int]:
        return {name: p.pid for name, p in self._stack.processes.items()}

    # --- what the stack says --------------------------------------------------------------------
    @property
    def truth(self) -> dict | None:
        """The latest ground-truth sample (``quadpath_interfaces.truth.truth_sample``), or None."""
        from quadpath_interfaces.truth import truth_samples

        with self._cond:
            if self._truth is None and self._truth_raw is not None:
                self._truth = truth_samples(self._truth_raw)[-1]
            return self._truth

    @property
    def status(self) -> dict | None:
        """The latest ``quadpath/<vehicle>/autopilot/status`` sample, or None."""
        with self._cond:
            if self._status is None and self._status_raw is not None:
                self._status = json.loads(self._status_raw)
            return self._status

    @property
    def sim_time(self) -> float | None:
        truth = self.truth
        return None if truth is None else float(truth["t"])

    @property
    def altitude(self) -> float | None:
        """Metres above home (−down), from ground truth."""
        truth = self.truth
        return None if truth is None else -float(truth["position_ned"][2])

    # --- waits in simulated time ----------------------------------------------------------------
    def wall_limit(self, timeout_sim_s: float) -> float:
        """The wall-clock bound of a wait of ``timeout_sim_s`` simulated seconds."""
        return 60.0 + self.wall_factor * max(timeout_sim_s, 0.0)

    def wait_until(self, predicate: Callable[[StackHandle], Any], timeout_sim_s: float, what: str = "condition",
                   wall_timeout_s: float | None = None):
        """Wait until ``predicate(handle)`` is truthy (and return it), at most ``timeout_sim_s`` of simulated
        time from the first sample seen here, and never longer than the wall bound."""
        wall_end = time.perf_counter() + (self.wall_limit(timeout_sim_s) if wall_timeout_s is None else wall_timeout_s)
        sim_start = self.sim_time
        while True:
            seen = predicate(self)
            if seen:
                return seen
            now = self.sim_time
            if sim_start is None:
                sim_start = now
            elif now is not None and now - sim_start > timeout_sim_s:
                raise StackTimeout(f"{what}: not within {timeout_sim_s:g} s of simulated time "
                                   f"(t = {now:.3f} s){self._situation()}")
            if time.perf_counter() > wall_end:
                raise StackTimeout(f"{what}: not within the wall-clock bound of a {timeout_sim_s:g} s wait "
                                   f"(simulated time {'none yet' if now is None else f'{now:.3f} s'}; in lockstep "
                                   f"it waits for a lockstep client){self._situation()}")
            for name in ("sitl", "autopilot"):
                proc = self._stack.processes.get(name)
                if proc is not None and not proc.running():
                    raise StackTimeout(f"{what}: {name} stopped (exit {proc.popen.returncode}):\n{proc.tail()}")
            with self._cond:
                self._cond.wait(0.2)

    def wait_sim(self, seconds: float) -> float:
        """Let ``seconds`` of simulated time pass; returns the simulated time then."""
        holder: dict = {}

        def passed(h: StackHandle):
            now = h.sim_time
            if now is None:
                return False
            holder.setdefault("start", now)
            return now - holder["start"] >= seconds - 1e-9 and now

        return self.wait_until(passed, seconds + 1.0, f"{seconds:g} s of simulated time")

    def wait_altitude(self, lo: float, hi: float, timeout_sim_s: float = 30.0) -> float:
        """Until the true altitude (m above home) is within [lo, hi]; returns it."""
        def inside(h: StackHandle) -> bool:
            alt = h.altitude
            return alt is not None and lo <= alt <= hi

        self.wait_until(inside, timeout_sim_s, f"altitude in [{lo:g}, {hi:g}] m")
        return self.altitude

    def wait_mode(self, mode: str, timeout_sim_s: float = 30.0) -> dict:
        """Until the autopilot is in ``mode`` (PX4's names: OFFBOARD, AUTO.LOITER, AUTO.LAND …)."""
        want = mode.upper()
        return self.wait_until(lambda h: h._status_if(lambda s: s.get("mode") == want), timeout_sim_s,
                               f"mode {want}")

    def wait_armed(self, timeout_sim_s: float = 30.0) -> dict:
        return self.wait_until(lambda h: h._status_if(lambda s: s.get("armed") is True), timeout_sim_s, "armed")

    def wait_disarmed(self, timeout_sim_s: float = 30.0) -> dict:
        return self.wait_until(lambda h: h._status_if(lambda s: s.get("armed") is False), timeout_sim_s, "disarmed")

    def wait_landed(self, timeout_sim_s: float = 60.0) -> dict:
        """Until the autopilot's land detector says ON_GROUND."""
        return self.wait_until(lambda h: h._status_if(lambda s: s.get("landed_state") == "ON_GROUND"), timeout_sim_s,
                               "landed")

    def _status_if(self, test: Callable[[dict], bool]) -> dict | None:
        status = self.status
        return status if status is not None and test(status) else None

    def _situation(self) -> str:
        status = self.status or {}
        keep = {k: status.get(k) for k in ("t", "mode", "armed", "landed_state", "failsafe")}
        truth = self.truth
        where = "" if truth is None else f"; position NED {[round(v, 3) for v in truth['position_ned']]}"
        return f"; autopilot {keep}{where}"

    # --- results ---------------------------------------------------------------------------------
    @property
    def truth_path(self) -> Path:
        return self.run_dir / "truth.bin"

    def truth_log(self):
        """The truth log as written so far (complete once the simulator stopped)."""
        from quadpath_interfaces.truth import TruthLog

        return TruthLog.read(self.truth_path)

    def tail(self, name: str, lines: int = 30) -> str:
        proc = self._stack.processes.get(name)
        return "" if proc is None else proc.tail(lines)

    def metrics(self, record, *, stop_sim: bool = False, wall_time_s: float | None = None) -> dict:
        """``quadpath fly``'s metrics of ``record`` (a FlightRecord) flown on this stack (module docstring)."""
        from tools.metrics import flight_metrics

        record_path = self.run_dir / "guidance.json"
        record.write(record_path)
        sitl = self._stack.processes.get("sitl")
        if stop_sim:
            self._stack.stop("sitl")
        elif sitl is not None and sitl.running():
            last = max([0.0, *(t for t in record.events.values() if isinstance(t, (int, float)))])
            self.wait_until(lambda h: (h.sim_time or 0.0) >= last + FLUSH_MARGIN_S, FLUSH_MARGIN_S + 5.0,
                            f"simulated time {last + FLUSH_MARGIN_S:.1f} s (the truth log past the flight)")
        summary = self.run_dir / "sitl.json"
        wall = time.perf_counter() - self._started_wall if wall_time_s is None else wall_time_s
        metrics = flight_metrics(self.truth_path, record_path, summary if summary.exists() else None, wall,
                                 self.seed, extra={"run_dir": str(self.run_dir)})
        (self.run_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, default=_json_default))
        return metrics

    # --- the end --------------------------------------------------------------------------------
    def stop(self) -> dict[str, int]:
        """Stop everything (SIGTERM, bounded wait, SIGKILL, by PID); returns the exit codes."""
        if self._closed:
            return {}
        self._closed = True
        try:
            for sub in self._subs:
                try:
                    sub.undeclare()
                except Exception:  # a late zenoh callback or a closed session must not fail teardown
                    pass
            if self._session is not None:
                try:
                    self._session.close()
                except Exception:
                    pass
        finally:
            codes = self._stack.stop_all()
        return codes


def _json_default(value):
    return None if isinstance(value, float) and not math.isfinite(value) else str(value)


def _wait_listening(port: int, proc, wall_timeout_s: float) -> None:
    """Until something accepts TCP connections on 127.0.0.1:port (the simulator's zenoh endpoint)."""
    end = time.perf_counter() + wall_timeout_s
    while time.perf_counter() < end:
        if not proc.running():
            raise RuntimeError(f"the simulator stopped (exit {proc.popen.returncode}):\n{proc.tail()}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.1)
    raise RuntimeError(f"the simulator did not open its zenoh endpoint within {wall_timeout_s:g} s:\n{proc.tail()}")


def start_stack(run_dir: Path, *, airframe: str | None = None, wind: str = "none", seed: int = 0,
                spawn: tuple[float, float, float] = (0.0, 0.0, 0.0), spawn_yaw_deg: float = 0.0,
                airborne: bool = False, lockstep: bool = True, speed: float = 1.0, latency_ms: float = 0.0,
                params: dict[str, float] | None = None, battery_charge: float = 1.0, gcs_streams: str = "default",
                wait_client_s: float = 60.0,
                max_sim_time_s: float | None = None, truth_every: int = 5, wall_factor: float | None = None,
                signing_key: str | Path | None = None, sensors: str = "ideal", estimator: str = "truth",
                log_level: str = "INFO") -> StackHandle:
    """sitl + autopilot on free ports, their logs and truth log in ``run_dir`` (module docstring)."""
    from guidance.flight_plan import FINISH_LAND, START_GROUND, START_HOVER
    from quadpath_interfaces.airframe import DEFAULT_AIRFRAME
    from quadpath_interfaces.bus import open_session
    from sitl.sensor_profile import load_sensor_profile
    from sitl.wind import check_wind_spec
    from tools.flight import ESTIMATORS, check_ends, estimate_params, settle_tolerances
    from tools.launch import Stack, pace_arguments

    check_wind_spec(wind)  # ValueError naming the spellings (none, paper, constant:N,E[,D], dryden[:W20[,HEADING]])
    load_sensor_profile(sensors)  # ValueError naming what is wrong with it
    if estimator not in ESTIMATORS:
        raise ValueError(f"estimator must be one of {', '.join(ESTIMATORS)}, not {estimator!r}")
    if not speed > 0:
        raise ValueError("speed must be positive")
    if gcs_streams not in ("default", "heartbeat"):
        raise ValueError(f"gcs_streams must be 'default' or 'heartbeat', not {gcs_streams!r}")
    north, east, down = (float(v) for v in spawn)
    if airborne and not down < 0.0:
        raise ValueError(f"an airborne start needs the spawn above the ground (down < 0), not down={down:g}")
    check_ends(START_HOVER if airborne else START_GROUND, FINISH_LAND, estimator)
    airframe = airframe or DEFAULT_AIRFRAME
    if wall_factor is None:
        wall_factor = 10.0 if lockstep else 3.0 / speed
    run_dir = Path(run_dir)
    stack = Stack(run_dir, log_level=log_level)
    session = None
    try:
        mode = pace_arguments(lockstep, speed, None)
        limits = [] if max_sim_time_s is None else ["--max-sim-time", str(max_sim_time_s)]
        sitl = stack.start_sitl("--spawn", f"{north},{east},{down}", "--spawn-yaw-deg", str(spawn_yaw_deg),
                                "--airframe", airframe, "--wind", wind, "--seed", str(int(seed)),
                                "--truth-log", str(run_dir / "truth.bin"), "--summary", str(run_dir / "sitl.json"),
                                "--truth-every", str(int(truth_every)), "--sensors", str(sensors),
                                *(["--airborne"] if airborne else []), *limits, *mode)
        ap_args = ["--airframe", airframe, "--param", f"QP_LINK_LAT_MS={latency_ms}", "--tlog",
                   str(run_dir / "gcs.tlog"), "--gcs-streams", gcs_streams, "--battery-charge", str(battery_charge),
                   *estimate_params(estimator, str(sensors))]  # before the user's own params: theirs win
        for name, value in (params or {}).items():
            ap_args += ["--param", f"{name}={value}"]
        if lockstep:
            ap_args += ["--lockstep-wait-client", str(wait_client_s)]
        if signing_key is not None:
            ap_args += ["--signing-key", str(Path(signing_key).resolve())]
        autopilot = stack.start_autopilot(*ap_args)
        _wait_listening(stack.ports.zenoh, sitl, 60.0)
        session = open_session(connect=[stack.ports.zenoh_endpoint])
        if not autopilot.running():
            raise RuntimeError(f"the autopilot stopped (exit {autopilot.popen.returncode}):\n{autopilot.tail()}")
        return StackHandle(stack, session, lockstep, speed, seed, wall_factor,
                           settle_tolerances(wind, estimator))
    except BaseException:
        if session is not None:
            session.close()
        stack.stop_all()
        raise


@pytest.fixture
def quadpath_stack(tmp_path):
    """A factory: ``quadpath_stack(**options) -> StackHandle`` (tools.pytest_plugin's docstring)."""
    handles: list[StackHandle] = []

    def factory(*, run_dir: Path | str | None = None, **options) -> StackHandle:
        folder = Path(run_dir) if run_dir is not None else tmp_path / (
            "stack" if not handles else f"stack-{len(handles) + 1}")
        handle = start_stack(folder, **options)
        handles.append(handle)
        return handle

    yield factory
    errors = []
    for handle in reversed(handles):
        try:
            handle.stop()
        except Exception as exc:  # stop the others all the same
            errors.append(exc)
    if errors:
        raise errors[0]
