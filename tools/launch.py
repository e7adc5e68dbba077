"""Starting and stopping the three programs: free ports, one log folder per run, clean shutdown.

Every process is started by PID in its own session, its output to ``<run dir>/<name>.log``, and is
always stopped the same way: SIGTERM, a bounded wait, then SIGKILL.  ``Stack`` is a context manager,
so a failure or a Ctrl-C in the launcher still stops everything it started.

A launcher watches its processes: ``Stack.casualty()`` is the first one that stopped when it should
not have (each process declares the exit statuses that are its own end of a run), and
``stop_after_casualty`` lets the others react for a moment (the autopilot tells of a lost simulator,
the simulator of a silent autopilot), stops them in order and returns the report a user reads: who
stopped, how, the end of its log, what the others said meanwhile and how they stopped.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from quadpath_interfaces.fleet import (
    DEFAULT_SPACING_M,
    VehiclePorts,
    origins_ned,
    system_id,
    vehicle_home,
    vehicle_ports,
)
from quadpath_interfaces.geodesy import Home
from quadpath_interfaces.mavlink import LOOPBACK

if TYPE_CHECKING:
    from typing_extensions import Self

log = logging.getLogger(__name__)

_handed_out: set[int] = set()
#: BLAS / OpenMP pools off in the programs: small scipy solves ran ~10× slower with them on 2 busy cores
SINGLE_THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
#: wall s the survivors of a casualty run on before teardown: the autopilot's QP_SIM_LOSS_T (0.5 s) and
#: the simulator's AUTOPILOT_LOSS_S (1.5 s), plus a margin, so their own reactions are in their logs
REACTION_GRACE_S = 2.5
CASUALTY_LOG_LINES = 10  # lines of the stopped process's log in the report
#: set by ``bind_programs_to_this_process``: every program started from here on dies with this process
_bound_to: int | None = None


def bind_programs_to_this_process() -> None:
    """From now on every program a ``Stack`` of this process starts dies with it, even killed
    (``tools.lifeline``): a campaign worker calls it, so a dead worker leaves no orphan stack.  The
    programs must then be started from a thread that lives as long as the process."""
    global _bound_to
    _bound_to = os.getpid()


def free_port(kind: int = socket.SOCK_DGRAM) -> int:
    """A port on 127.0.0.1 that is free for both UDP and TCP right now (never the same twice here)."""
    for _ in range(200):
        with socket.socket(socket.AF_INET, kind) as s:
            s.bind((LOOPBACK, 0))
            port = s.getsockname()[1]
        other = socket.SOCK_STREAM if kind == socket.SOCK_DGRAM else socket.SOCK_DGRAM
        try:
            with socket.socket(socket.AF_INET, other) as s:
                s.bind((LOOPBACK, port))
        except OSError:
            continue
        if port not in _handed_out:
            _handed_out.add(port)
            return port
    raise RuntimeError("no free port on 127.0.0.1")


def free_port_block(count: int) -> int:
    """The first of ``count`` consecutive ports on 127.0.0.1 free for UDP and TCP right now (a base
    port of a fleet's link: vehicle i on base + i); ``free_port`` for one."""
    if count == 1:
        return free_port()
    for _ in range(200):
        base = free_port()
        block = range(base, base + count)
        if base + count > 65535 or any(p in _handed_out for p in block[1:]):
            continue
        if all(_bindable(p) for p in block[1:]):
            _handed_out.update(block)
            return base
    raise RuntimeError(f"no {count} consecutive free ports on 127.0.0.1")


def _bindable(port: int) -> bool:
    for kind in (socket.SOCK_DGRAM, socket.SOCK_STREAM):
        try:
            with socket.socket(socket.AF_INET, kind) as s:
                s.bind((LOOPBACK, port))
        except OSError:
            return False
    return True


@dataclass(frozen=True)
class StackPorts:
    """All the ports of one stack: PX4 SITL's by default, free ones for tests and `fly`.  With several
    vehicles these are vehicle 0's, each link's base: vehicle i's are ``vehicle(i)`` (fleet layout)."""

    sim: int = 4560
    gcs_bind: int = 18570
    gcs_remote: int = 14550
    api_bind: int = 14580
    api_remote: int = 14540
    zenoh: int = 7447

    @classmethod
    def allocate(cls, vehicles: int = 1) -> StackPorts:
        """Free ports; for several vehicles a free block of ports per link base (the GCS remote and
        zenoh are shared)."""
        if vehicles == 1:
            return cls(*(free_port() for _ in range(6)))
        block = partial(free_port_block, vehicles)
        return cls(block(), block(), free_port(), block(), block(), free_port())

    def vehicle(self, index: int) -> VehiclePorts:
        return vehicle_ports(index, self.sim, self.gcs_bind, self.gcs_remote, self.api_bind, self.api_remote)

    @property
    def zenoh_endpoint(self) -> str:
        return f"tcp/{LOOPBACK}:{self.zenoh}"


def pace_arguments(lockstep: bool, speed: float, max_speed: float | None) -> list[str]:
    """The simulator's pace options: real time at ``speed``, or lockstep capped at ``max_speed`` (or not)."""
    if not lockstep:
        return ["--realtime", "--speed", str(speed)]
    return [] if max_speed is None else ["--max-speed", str(max_speed)]


def exit_status(returncode: int | None) -> str:
    """A return code as a user reads it: "exit 0", "exit 2", "killed by SIGKILL"."""
    if returncode is None:
        return "running"
    if returncode < 0:
        try:
            return f"killed by {signal.Signals(-returncode).name}"
        except ValueError:
            return f"killed by signal {-returncode}"
    return f"exit {returncode}"


@dataclass
class Process:
    name: str
    popen: subprocess.Popen
    log_path: Path
    started: float = field(default_factory=time.perf_counter)
    #: exit statuses that are this process's own end of a run (the simulator's time limit, a guidance
    #: whose flight is over); any other exit, and any exit at all if empty, is a casualty
    run_ends: frozenset[int] = frozenset()

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None

    def failed(self) -> bool:
        """Stopped, and not as its run's own end."""
        return not self.running() and self.popen.returncode not in self.run_ends

    def wait(self, timeout: float | None) -> int | None:
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, grace_s: float = 5.0) -> int:
        """SIGTERM, wait, SIGKILL: by PID, always bounded."""
        if self.running():
            try:
                os.kill(self.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            if self.wait(grace_s) is None:
                log.warning("%s (pid %d) did not stop: killing it", self.name, self.pid)
                try:
                    os.kill(self.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self.wait(grace_s)
        return self.popen.returncode if self.popen.returncode is not None else -9

    def tail(self, lines: int = 20) -> str:
        try:
            return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def log_size(self) -> int:
        try:
            return self.log_path.stat().st_size
        except OSError:
            return 0

    def log_since(self, offset: int, lines: int) -> list[str]:
        """The last ``lines`` lines written to the log after byte ``offset``."""
        try:
            with open(self.log_path, "rb") as fh:
                fh.seek(offset)
                return fh.read().decode(errors="replace").splitlines()[-lines:]
        except OSError:
            return []


class Stack:
    """The programs of one run, started on ``ports`` with their logs in ``run_dir``.

    ``names``: several vehicles in one world (one simulator; an autopilot and a guidance each, started
    with ``index=i``), their origins a row ``spacing_m`` apart along ``row_bearing_deg``
    (quadpath_interfaces.fleet).  One vehicle: ``vehicle``, and the processes are named ``sitl``,
    ``autopilot``, ``guidance``; several: ``autopilot_<name>``, ``guidance_<name>``."""

    def __init__(self, run_dir: Path, ports: StackPorts | None = None, vehicle: str = "quad",
                 log_level: str = "INFO", names: list[str] | None = None, spacing_m: float = DEFAULT_SPACING_M,
                 row_bearing_deg: float = 0.0, home: Home | None = None):
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.names = list(names) if names else [vehicle]
        self.ports = ports or StackPorts.allocate(len(self.names))
        self.vehicle = self.names[0]
        self.log_level = log_level
        self.spacing_m = spacing_m
        self.row_bearing_deg = row_bearing_deg
        self.home = home or Home()  # the world's: vehicle i's local origin is moved from it
        self.processes: dict[str, Process] = {}
        self.realtime = False  # the simulator paces itself to the wall clock (start_sitl --realtime)

    @property
    def count(self) -> int:
        return len(self.names)

    def process_name(self, program: str, index: int = 0) -> str:
        """``autopilot`` alone, ``autopilot_quad1`` among several vehicles."""
        return program if self.count == 1 else f"{program}_{self.names[index]}"

    def origins_ned(self) -> list[tuple]:
        """Each vehicle's local origin in the world's NED frame."""
        return origins_ned(self.count, self.spacing_m, math.radians(self.row_bearing_deg))

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()

    def start(self, name: str, module: str, args: list[str]) -> Process:
        cmd = [sys.executable, "-m", module, *args, "--log-level", self.log_level]
        if _bound_to == os.getpid():  # (a forked child of a bound process is not bound)
            from tools.lifeline import command

            cmd = command(_bound_to, cmd)
        log_path = self.run_dir / f"{name}.log"
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        for var in SINGLE_THREAD_ENV:  # each program is one thread: a BLAS thread pool only fights the others
            env.setdefault(var, "1")
        with open(log_path, "w") as fh:  # the child keeps its own descriptor
            popen = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     env=env, start_new_session=True)
        proc = Process(name, popen, log_path)
        self.processes[name] = proc
        log.info("started %s (pid %d)", name, proc.pid)
        log.debug("%s: %s", name, " ".join(cmd))
        return proc

    def start_sitl(self, *extra: str) -> Process:
        p = self.ports
        self.realtime = "--realtime" in extra
        fleet = [] if self.count == 1 else [
            "--vehicles", str(self.count), "--vehicle-names", ",".join(self.names), "--spacing", str(self.spacing_m),
            "--row-bearing-deg", str(self.row_bearing_deg), "--home", ",".join(map(str, self.home))]
        return self.start("sitl", "sitl", ["--port", str(p.sim), "--vehicle", self.vehicle,
                                           "--zenoh-listen", p.zenoh_endpoint, *fleet, *extra])

    def start_autopilot(self, *extra: str, index: int = 0) -> Process:
        """The autopilot (of vehicle ``index``), told how the simulator is paced: in real time a silent
        simulator is lost (QP_SIM_LOSS_T), in lockstep simulated time just stands still.  Among
        several vehicles it gets its ports, MAV_SYS_ID (index + 1) and home (its local origin)."""
        p = self.ports.vehicle(index)
        pacing = ["--realtime-sim"] if self.realtime else []
        fleet = [] if self.count == 1 else [
            "--system-id", str(system_id(index)),
            "--home", ",".join(repr(v) for v in vehicle_home(self.home, self.origins_ned()[index]))]
        return self.start(self.process_name("autopilot", index), "autopilot", [
            "--sim-port", str(p.sim), "--gcs", f"{p.gcs_bind}:{p.gcs_remote}", "--api", f"{p.api_bind}:{p.api_remote}",
            "--vehicle", self.names[index], "--zenoh-connect", self.ports.zenoh_endpoint, *fleet, *pacing, *extra])

    def start_guidance(self, *extra: str, index: int = 0) -> Process:
        p = self.ports.vehicle(index)
        fleet = [] if self.count == 1 else ["--system-id", str(system_id(index))]
        return self.start(self.process_name("guidance", index), "guidance", [
            "--bind-port", str(p.api_remote), "--autopilot-port", str(p.api_bind), "--vehicle", self.names[index],
            "--zenoh-connect", self.ports.zenoh_endpoint, *fleet, *extra])

    def stop(self, name: str, grace_s: float = 5.0) -> int | None:
        proc = self.processes.get(name)
        return None if proc is None else proc.stop(grace_s)

    def stop_all(self, grace_s: float = 5.0) -> dict[str, int]:
        # guidance first (it talks to the autopilot), the simulator last (it owns the truth log)
        order = [self.process_name(program, i) for program in ("guidance", "autopilot") for i in range(self.count)]
        order = [n for n in order + ["sitl"] if n in self.processes]
        order += [n for n in self.processes if n not in order]
        return {name: self.processes[name].stop(grace_s) for name in order}

    def casualty(self) -> Process | None:
        """The first process, in start order, that stopped when it should not have."""
        return next((proc for proc in self.processes.values() if proc.failed()), None)

    def stop_after_casualty(self, dead: Process, grace_s: float = REACTION_GRACE_S) -> str:
        """Let the others run ``grace_s`` wall seconds so their reaction reaches their logs, stop
        them in order, and return the report: who stopped and how, its log's last lines, what each
        other process logged meanwhile, how each was stopped."""
        survivors = [proc for proc in self.processes.values() if proc is not dead and proc.running()]
        offsets = {proc.name: proc.log_size() for proc in survivors}
        lines = [f"{dead.name} (pid {dead.pid}) stopped unexpectedly: {exit_status(dead.popen.returncode)}",
                 f"  its log ({dead.log_path}) ends:"]
        lines += [f"    {line}" for line in dead.tail(CASUALTY_LOG_LINES).splitlines()] or ["    (empty)"]
        deadline = time.perf_counter() + grace_s
        while survivors and time.perf_counter() < deadline and any(proc.running() for proc in survivors):
            time.sleep(0.1)
        for proc in survivors:
            said = proc.log_since(offsets[proc.name], CASUALTY_LOG_LINES)
            if said:
                lines.append(f"  {proc.name} meanwhile:")
                lines += [f"    {line}" for line in said]
        stopped = self.stop_all()
        lines.append("  then stopped: " + ", ".join(
            f"{name} ({exit_status(rc)})" for name, rc in stopped.items() if name != dead.name))
        return "\n".join(lines)
