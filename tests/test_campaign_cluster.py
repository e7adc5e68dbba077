"""Campaigns on Dask (tools.runner, tools.sweep_run): a small sweep flown by a 2-worker local cluster
and by a cluster of separate ``dask scheduler`` + ``dask worker`` processes gives, run for run, the
same numbers and the same truth log (SHA-256) as the same runs flown one after another on one stack
without Dask; a worker killed mid-campaign loses no run and leaves no orphan; re-running a campaign
flies only the runs it has no row for."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tools.launch import free_port
from tools.runner import Job, Runner, WarmStack, worker_stack_pids
from tools.sweep import load_sweep
from tools.sweep_run import STORE, measure, run_sweep

pytestmark = pytest.mark.integration

#: 2 followers × (no wind + the paper's wind, seed 3): 4 runs of 1.5 simulated seconds
SWEEP = """
[campaign]
name = "cluster-test"
duration_s = 1.5

[sweep]
followers = ["nlgl", "backstepping"]
winds = ["none", "paper"]
seeds = [3]
"""
#: what depends on the machine and not on the flight
WALL_CLOCK = ("wall_s", "worker", "compute_us_mean")
BOUNDED_WAIT_S = 60.0


def sweep_file(tmp_path: Path) -> Path:
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)
    return path


def process_tree(pid: int) -> set[int]:
    """``pid`` and its descendants, from /proc."""
    children: dict[int, list[int]] = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        children.setdefault(int(fields[1]), []).append(int(stat.parent.name))
    tree, todo = set(), [pid]
    while todo:
        tree.add(p := todo.pop())
        todo += children.get(p, [])
    return tree


def tcp_listeners(pids: set[int]) -> list[str]:
    """The local addresses ("127.0.0.1:PORT", "0.0.0.0:PORT", v6 as hex) these processes listen on."""
    inodes = set()
    for pid in pids:
        for fd in Path(f"/proc/{pid}/fd").glob("*"):
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    out = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            cols = line.split()
            if cols[3] == "0A" and cols[9] in inodes:  # LISTEN
                host, port = cols[1].split(":")
                name = ".".join(str(int(host[i:i + 2], 16)) for i in (6, 4, 2, 0)) if len(host) == 8 else host
                out.append(f"{name}:{int(port, 16)}")
    return out


def flight_part(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in WALL_CLOCK}


def serial_rows(tmp_path: Path) -> dict[str, dict]:
    """The sweep's runs flown in reverse order, one after another on one stack in this process."""
    sweep = load_sweep(sweep_file(tmp_path))
    warm = WarmStack(tmp_path / "serial-stack", "serial")
    rows = {}
    try:
        for r in reversed(sweep.runs()):
            job = Job(sweep.name, r.follower, r.condition, sweep.laps, r.spec, tmp_path / "serial" / r.name,
                      r.airframe, r.path, r.sensors, keep_truth=False)
            rows[r.key] = {**r.columns(), **measure(warm.fly(job))}
    finally:
        warm.close()
    assert len(rows) == 4 and all(row["status"] == "ok" and row["truth_sha256"] for row in rows.values())
    return rows


def alive(pid: int) -> bool:
    """Running (a zombie left for a reaper that never comes counts as gone)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return False


def wait_gone(pids: list[int], timeout_s: float = BOUNDED_WAIT_S) -> list[int]:
    deadline = time.monotonic() + timeout_s
    while (left := [p for p in pids if alive(p)]) and time.monotonic() < deadline:
        time.sleep(0.2)
    return left


def stop(proc: subprocess.Popen) -> None:
    """terminate → bounded wait → kill, by PID."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(20.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10.0)


def busy_worker(client, plugin: str) -> tuple[str, list[int], list[str]]:
    """A worker holding a run with its stack's programs running, and its task keys (bounded wait)."""
    deadline = time.monotonic() + BOUNDED_WAIT_S
    while time.monotonic() < deadline:
        for worker, keys in client.processing().items():
            if keys and (pids := client.run(worker_stack_pids, plugin, workers=[worker])[worker]):
                return worker, pids, list(keys)
        time.sleep(0.1)
    raise AssertionError("no worker was flying a run: nothing left to lose")


def test_a_local_cluster_flies_a_sweep_as_one_stack_does_and_resumes(tmp_path):
    serial = serial_rows(tmp_path)
    sweep = load_sweep(sweep_file(tmp_path))
    out = tmp_path / "campaign"
    first = run_sweep(sweep, out, jobs=2)
    assert first["flown"] == 4 and first["workers"] == 2 and first["lost"] == 0
    rows = {r["key"]: r for r in first["rows"]}
    assert {k: flight_part(r) for k, r in rows.items()} == {k: flight_part(r) for k, r in serial.items()}
    on_disk = json.loads((out / "results.json").read_text())
    assert [r["key"] for r in on_disk["rows"]] == [r.key for r in sweep.runs()]
    assert (out / "results.csv").read_text().count("\n") == 1 + 4
    assert (out / "mean_distance.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| nlgl |" in (out / "report.md").read_text()
    assert not list((out / "runs").glob("*/truth.bin"))  # measured on the worker, then dropped

    again = run_sweep(sweep, out, jobs=2)  # everything done: nothing flies, no cluster starts
    assert again["flown"] == 0 and again["reused"] == 4 and again["workers"] == 0
    assert again["rows"] == first["rows"]

    lines = (out / STORE).read_text().splitlines()
    dropped = json.loads(lines[1])["key"]
    (out / STORE).write_text("\n".join(lines[:1] + lines[2:]) + "\n")  # as if killed before that run's row
    resumed = run_sweep(sweep, out, jobs=1)
    assert resumed["flown"] == 1 and resumed["reused"] == 3
    assert flight_part({r["key"]: r for r in resumed["rows"]}[dropped]) == flight_part(serial[dropped])


def test_a_cli_cluster_loses_no_run_when_a_worker_is_killed_mid_campaign(tmp_path):
    serial = serial_rows(tmp_path)
    sweep = load_sweep(sweep_file(tmp_path))
    runs = sweep.runs()
    jobs = [Job(sweep.name, r.follower, r.condition, sweep.laps, r.spec, tmp_path / "cluster" / r.name, r.airframe,
                r.path, r.sensors, keep_truth=False) for r in runs]
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ)
    logs = tmp_path / "dask-logs"
    logs.mkdir()
    started: list[subprocess.Popen] = []

    def start(name: str, args: list[str]) -> subprocess.Popen:
        with open(logs / f"{name}.log", "w") as fh:
            proc = subprocess.Popen([sys.executable, "-m", "dask", *args], stdout=fh, stderr=subprocess.STDOUT,
                                    stdin=subprocess.DEVNULL, env=env, start_new_session=True)
        started.append(proc)
        return proc

    programs: set[int] = set()
    worker_pids: set[int] = set()
    try:
        # --no-dashboard alone still serves HTTP (health, metrics) on 0.0.0.0: that address is given too
        start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard",
                            "--dashboard-address", "127.0.0.1:0"])
        start("workers", ["worker", address, "--nworkers", "2", "--nthreads", "1", "--host", "127.0.0.1",
                          "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--memory-limit", "0",
                          "--name", "w"])
        with Runner(tmp_path / "stacks", scheduler=address) as runner:
            client = runner.client
            client.wait_for_workers(2, timeout=BOUNDED_WAIT_S)
            assert all(a.startswith("tcp://127.0.0.1:") for a in client.scheduler_info()["workers"])
            listening = tcp_listeners(set().union(*(process_tree(proc.pid) for proc in started)))
            assert listening and all(a.startswith("127.0.0.1:") for a in listening), listening  # no 0.0.0.0
            rows, killed = {}, None
            for i, measured in runner.stream(jobs, reduce=measure):
                rows[runs[i].key] = {**runs[i].columns(), **measured}
                if killed is None:  # the first run is in: kill a worker that holds another, mid-flight
                    victim, stack, keys = busy_worker(client, runner.plugin_name)
                    pid = client.run(os.getpid, workers=[victim])[victim]
                    worker_pids.add(pid)
                    programs.update(stack)
                    os.kill(pid, signal.SIGKILL)
                    killed = (pid, stack)
                    lost = [runs[int(str(k).split("-")[-2])].key for k in keys]  # fly-<name>-<index>-<nonce>
            # the dead worker's stack went with it (tools.lifeline): no orphan flies on
            assert killed and killed[1] and wait_gone(killed[1]) == []
            for pids in client.run(worker_stack_pids, runner.plugin_name).values():
                programs.update(pids)
            worker_pids.update(client.run(os.getpid).values())
        assert len(rows) == 4 and all(r["status"] == "ok" for r in rows.values()), rows
        # the killed worker's runs were flown again, by another stack (its name holds its worker's PID)
        assert lost and all(f"-{killed[0]}-" not in rows[k]["worker"] for k in lost)
        assert {k: flight_part(r) for k, r in rows.items()} == {k: flight_part(r) for k, r in serial.items()}
        # the runner's exit stopped every stack; the workers stay up for the cluster's next client
        assert wait_gone(sorted(programs)) == []
    finally:
        for proc in reversed(started):
            stop(proc)
        assert wait_gone(sorted(worker_pids | programs), 30.0) == []
