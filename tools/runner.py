"""The campaign runner: runs spread over Dask distributed workers, each keeping a stack warm.

One task is one lockstep run (``fly_on_worker``).  Each worker process holds one ``WarmStack``
(sitl + autopilot + ``guidance --serve``, ``tools.campaign.CampaignStack``), brought up by its first
run and kept from run to run; it is replaced after a failure or for a run on another airframe or
sensor profile, and stopped when the worker closes.  Every run is lockstep and read on its own clock,
so which worker flies a run changes nothing in its result, to the last bit.

* ``Runner(root, jobs)``: a ``LocalCluster`` of ``jobs`` single-threaded worker processes, every
  listener on 127.0.0.1 (scheduler, its HTTP server on a free port, nannies, workers; no worker dashboards).
* ``Runner(root, scheduler="tcp://HOST:PORT")``: an existing cluster (``dask scheduler`` and
  ``dask worker … --nthreads 1`` on each machine, README "Large campaigns").

A worker's stack programs die with it (``tools.lifeline``), so a killed worker leaves no orphan; the
scheduler gives its run to another worker (Dask retries a task whose worker died, up to
``distributed.scheduler.allowed-failures`` times).  On zenoh each stack is ``campaign-<host>-<pid>``:
two workers, on one machine or on one zenoh bus, never answer each other's queries.
"""

from __future__ import annotations

import logging
import os
import re
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from distributed.diagnostics.plugin import WorkerPlugin

from quadpath_interfaces.airframe import DEFAULT_AIRFRAME
from quadpath_interfaces.flight_record import FlightRecord
from tools.campaign import CampaignStack, RunSpec, truth_digest
from tools.launch import LOOPBACK, bind_programs_to_this_process
from tools.metrics import Track

if TYPE_CHECKING:
    from typing_extensions import Self

log = logging.getLogger(__name__)

MAX_WALL_PER_SIM_S = 2.0  # a run slower than this (plus RUN_WALL_MARGIN_S) is declared stuck
RUN_WALL_MARGIN_S = 60.0
PLUGIN_NAME = "quadpath-warm-stack"
CLUSTER_START_TIMEOUT_S = 120.0  # the workers' first import of numpy/scipy/zenoh on a busy machine


@dataclass
class Job:
    """One run of a campaign, with what the tables and figures need to know about it."""

    campaign: str
    follower: str
    condition: str  # human label of the initial condition or variant, e.g. "x0 = 0.5 m"
    value: float | None  # the swept quantity (x0 m, yaw deg, L m) or None
    spec: RunSpec
    run_dir: Path
    airframe: str = DEFAULT_AIRFRAME
    group: str = ""  # evidence: which question the run answers
    sensors: str | None = None  # the sensor profile (sitl --sensors); None: the runner's
    keep_truth: bool = True  # False: the worker deletes the run's truth log once it is measured

    @property
    def name(self) -> str:
        return self.spec.name


@dataclass
class RunOutcome:
    job: Job
    wall_s: float
    record: FlightRecord | None = None
    track: Track | None = None
    wind_force_ne: np.ndarray | None = None  # (n, 2) N, aligned with track.t
    failure: str | None = None
    truth_digest: str | None = None  # SHA-256 of the truth rows on the run's clock (tools.campaign)
    worker: str | None = None  # the stack that flew it

    @property
    def ok(self) -> bool:
        return self.failure is None and self.track is not None

    @property
    def t(self) -> np.ndarray:
        """Time from the run's start."""
        return self.track.t - self.track.t[0]


# --- a worker's side ----------------------------------------------------------------------------
def vehicle_name(host: str, pid: int) -> str:
    """The zenoh name of a worker's stacks: unique per live process across machines, and a valid key
    chunk (letters, digits, '-' and '_' only)."""
    return "campaign-" + re.sub(r"[^A-Za-z0-9_-]+", "-", f"{host}-{pid}").strip("-")


class WarmStack:
    """One stack kept up from run to run; replaced after a failure or for another airframe or
    sensor profile.  Every call runs on one thread of its own that lives as long as the stack's owner,
    because the programs' lifeline (``tools.lifeline``) is tied to the thread that started them."""

    def __init__(self, root: Path, vehicle: str, log_level: str = "WARNING"):
        self.root = Path(root)
        self.vehicle = vehicle
        self.log_level = log_level
        self.stack: CampaignStack | None = None
        self.kind: tuple[str, str] | None = None  # (airframe, sensors) of the stack up now
        self.started: list[CampaignStack] = []  # every stack brought up, for the record
        self._thread = ThreadPoolExecutor(max_workers=1, thread_name_prefix="quadpath-stack")

    def fly(self, job: Job) -> RunOutcome:
        return self._thread.submit(self._fly, job).result()

    def close(self) -> None:
        """Stop the stack now, from the calling thread, even mid-run: that run fails at once (its
        programs are gone) instead of Ctrl-C waiting for it to end."""
        stack, self.stack = self.stack, None
        try:
            if stack is not None:
                stack.__exit__(None, None, None)
        finally:
            self._thread.shutdown(wait=True, cancel_futures=True)

    def call(self, fn: Callable, *args):
        """``fn(*args)`` on the stack's thread: a whole flight (``tools.flight.fly``) whose programs
        then die with this process too."""
        return self._thread.submit(fn, *args).result()

    def pids(self) -> list[int]:
        """The PIDs of the running programs of the latest stack (up, or coming up)."""
        if not self.started:
            return []
        return [p.pid for p in list(self.started[-1].stack.processes.values()) if p.running()]

    # on the stack's thread
    def _ensure(self, airframe: str, sensors: str) -> CampaignStack:
        if self.stack is not None and self.kind == (airframe, sensors):
            return self.stack
        self._close()
        stack = CampaignStack(self.root / f"stack-{len(self.started) + 1}", airframe=airframe,
                              log_level=self.log_level, sensors=sensors,
                              vehicle=f"{self.vehicle}-{len(self.started) + 1}")
        self.started.append(stack)
        stack.__enter__()
        self.stack, self.kind = stack, (airframe, sensors)
        return stack

    def _close(self) -> None:
        if self.stack is not None:
            stack, self.stack = self.stack, None
            stack.__exit__(None, None, None)

    def _fly(self, job: Job) -> RunOutcome:
        t0 = time.perf_counter()
        try:
            stack = self._ensure(job.airframe, job.sensors or "ideal")
            result = stack.run(job.spec, job.run_dir,
                               wall_timeout_s=RUN_WALL_MARGIN_S + MAX_WALL_PER_SIM_S * job.spec.duration_s)
        except Exception as exc:  # noqa: BLE001 -- one broken run must not end a campaign; its stack is replaced
            log.error("run %s failed: %s", job.name, exc)
            try:
                self._close()
            except Exception:
                log.exception("stopping a broken stack")
            return RunOutcome(job, time.perf_counter() - t0, failure=f"{type(exc).__name__}: {exc}",
                              worker=self.vehicle)
        failure = result.record.failure
        if result.track is None:
            failure = failure or "the follower never took over"
        wind = None
        if result.track is not None and job.spec.wind:
            rows = np.searchsorted(result.truth["t"], result.track.t)
            wind = result.truth.columns("wind_n", "wind_e")[rows]
        if not job.keep_truth:
            (Path(job.run_dir) / "truth.bin").unlink(missing_ok=True)
        return RunOutcome(job, time.perf_counter() - t0, result.record, result.track, wind, failure,
                          truth_digest(result.truth), stack.vehicle)


class StackPlugin(WorkerPlugin):
    """The Dask worker plugin that gives each worker its ``WarmStack`` (``worker.plugins[name]``).

    ``setup`` binds the programs to the worker process (a killed worker takes its stack along) and
    names the stack after the worker; ``teardown`` (the worker closing) stops it."""

    def __init__(self, root: Path, log_level: str = "WARNING", name: str = PLUGIN_NAME):
        self.name = name  # one per client: two campaigns on one cluster keep their own stacks
        self.root = Path(root)
        self.log_level = log_level
        self.stack: WarmStack | None = None

    def setup(self, worker) -> None:
        bind_programs_to_this_process()
        if getattr(worker, "nanny", None) and threading.current_thread() is threading.main_thread():
            # a terminal's Ctrl-C reaches the whole process group: the client (or the nanny) closes this
            # worker in order, stacks first, instead of each worker dying of it mid-run
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        vehicle = vehicle_name(socket.gethostname(), os.getpid())
        self.stack = WarmStack(self.root / vehicle, vehicle, self.log_level)

    def teardown(self, worker) -> None:
        if self.stack is not None:
            stack, self.stack = self.stack, None
            stack.close()


def _worker_stack(plugin_name: str, worker=None) -> WarmStack:
    from distributed import get_worker

    plugin = (worker or get_worker()).plugins.get(plugin_name)
    if plugin is None or plugin.stack is None:
        raise RuntimeError("this Dask worker has no quadpath stack plugin (Runner registers it)")
    return plugin.stack


def fly_on_worker(plugin_name: str, job: Job, reduce: Callable[[RunOutcome], Any] | None = None):
    """The task: fly ``job`` on this worker's warm stack; ``reduce(outcome)``, if given, runs here too
    and its (smaller) result is what goes back to the client."""
    outcome = _worker_stack(plugin_name).fly(job)
    return outcome if reduce is None else reduce(outcome)


def call_on_worker(plugin_name: str, fn: Callable, *args):
    """The task of a campaign whose runs are whole flights (``experiment realistic``): ``fn(*args)``
    on the worker's stack thread."""
    return _worker_stack(plugin_name).call(fn, *args)


def worker_stack_pids(plugin_name: str, dask_worker=None) -> list[int]:
    """The PIDs of a worker's stack programs, for tests and the curious:
    ``client.run(worker_stack_pids, runner.plugin_name)`` (which passes ``dask_worker``)."""
    return _worker_stack(plugin_name, dask_worker).pids()


# --- the client's side --------------------------------------------------------------------------
class Runner:
    """Runs flown on Dask workers.  A context manager: leaving it closes the client and the local
    cluster it started, whose workers stop their stacks.

    ``jobs`` single-threaded worker processes on 127.0.0.1, or the existing cluster at ``scheduler``
    (``jobs`` is then ignored: the cluster has the workers it has)."""

    def __init__(self, root: Path, jobs: int = 2, log_level: str = "WARNING", sensors: str = "ideal",
                 scheduler: str | None = None):
        if scheduler is None and jobs < 1:
            raise ValueError("--jobs must be at least 1")
        self.root = Path(root).resolve()
        self.jobs = jobs
        self.log_level = log_level
        self.sensors = sensors
        self.scheduler = scheduler
        self.cluster = None
        self.client = None
        self.plugin_name = f"{PLUGIN_NAME}-{os.urandom(4).hex()}"

    def __enter__(self) -> Self:
        from distributed import Client, LocalCluster

        # Dask's own INFO lines (each nanny and worker coming and going) only at --log-level INFO
        logging.getLogger("distributed").setLevel(self.log_level.upper())
        try:
            if self.scheduler is None:
                # every listener on loopback: the scheduler, each nanny and worker.  The scheduler's HTTP
                # server (health, metrics; the dashboard's pages only with bokeh) on a free loopback port:
                # with None it still takes the fixed :8787
                self.cluster = LocalCluster(n_workers=self.jobs, threads_per_worker=1, processes=True,
                                            host=LOOPBACK, dashboard_address=f"{LOOPBACK}:0",
                                            worker_dashboard_address=None, memory_limit=0,
                                            silence_logs=logging.ERROR)
                self.client = Client(self.cluster, timeout=CLUSTER_START_TIMEOUT_S)
            else:
                self.client = Client(self.scheduler, timeout=CLUSTER_START_TIMEOUT_S)
            self.client.register_plugin(StackPlugin(self.root, self.log_level, self.plugin_name),
                                        name=self.plugin_name)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            client, self.client = self.client, None
            try:  # every worker stops its stack now (a closing nanny gives its worker only a few seconds)
                client.unregister_worker_plugin(self.plugin_name)
            except Exception:  # closing must go on whatever the cluster says; a worker killed still takes its stack
                log.warning("removing the stack plugin", exc_info=True)
            client.close()
        if self.cluster is not None:
            cluster, self.cluster = self.cluster, None
            cluster.close()

    @property
    def workers(self) -> int:
        return len(self.client.scheduler_info(n_workers=-1)["workers"]) if self.client else 0

    def stream(self, jobs: list[Job], reduce: Callable[[RunOutcome], Any] | None = None
               ) -> Iterator[tuple[int, Any]]:
        """(index in ``jobs``, result) as each run finishes: the ``RunOutcome``, or ``reduce(outcome)``
        computed on the worker.  A run whose task failed (every worker that took it died, or the
        cluster broke) yields a failed outcome, or ``reduce`` of it here."""
        from distributed import as_completed

        # airframes and sensors together, so a worker's stack restarts rarely (Dask runs in about
        # the order submitted)
        order = sorted(range(len(jobs)), key=lambda i: (jobs[i].airframe, jobs[i].sensors or self.sensors))
        futures = {}
        for i in order:
            job = jobs[i] if jobs[i].sensors is not None else replace(jobs[i], sensors=self.sensors)
            key = f"fly-{job.name}-{i}-{os.urandom(4).hex()}"  # the index in jobs, second to last
            futures[self.client.submit(fly_on_worker, self.plugin_name, job, reduce, pure=False, key=key)] = (i, job)
        try:
            for future in as_completed(futures):
                i, job = futures.pop(future)
                try:
                    result = future.result()
                except Exception as exc:  # noqa: BLE001 -- a lost run is a failed row, not a lost campaign
                    log.error("run %s was not flown: %s", job.name, exc)
                    lost = RunOutcome(job, 0.0, failure=f"not flown: {type(exc).__name__}: {exc}")
                    result = lost if reduce is None else reduce(lost)
                future.release()
                yield i, result
        finally:
            for future in futures:  # interrupted: the runs not yet flown are withdrawn
                future.cancel()

    def calls(self, fn: Callable, arguments: list[tuple]) -> Iterator[tuple[int, Any, Exception | None]]:
        """(index, ``fn(*arguments[index])``, None) as each call finishes on a worker, or (index, None,
        the exception) for one that raised or was lost."""
        from distributed import as_completed

        futures = {self.client.submit(call_on_worker, self.plugin_name, fn, *args, pure=False): i
                   for i, args in enumerate(arguments)}
        try:
            for future in as_completed(futures):
                i = futures.pop(future)
                try:
                    yield i, future.result(), None
                except Exception as exc:  # noqa: BLE001 -- the caller makes it a failed row
                    yield i, None, exc
                future.release()
        finally:
            for future in futures:
                future.cancel()

    def run(self, jobs: list[Job], finished=None) -> list[RunOutcome]:
        """Fly ``jobs``; ``finished(outcome, done, total)`` is called once per run as it finishes.
        Returns the outcomes in the jobs' order."""
        outcomes: list[RunOutcome | None] = [None] * len(jobs)
        for done, (i, outcome) in enumerate(self.stream(jobs), 1):
            outcomes[i] = outcome
            if finished:
                finished(outcome, done, len(jobs))
        return outcomes
