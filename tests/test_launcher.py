"""The launcher tells you what happened: ``quadpath up`` and ``quadpath fly`` watch their processes;
one that stops unexpectedly is named with its exit status (the signal that killed it) and the end of
its log, the others get a moment to react (their words are in the report), are stopped in order, and
the launcher exits non-zero.  SIGTERM (or Ctrl-C) to the launcher is a clean, zero-exit stop of everything, for
``up`` and for ``fly``.

Autopilot loss: the simulator of a flight whose autopilot is killed stops stepping, keeps its truth
log complete to its last step and exits 0 on the launcher's SIGTERM."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from quadpath_interfaces.truth import TruthLog
from tests.mavlink_gcs import Gcs
from tools.launch import StackPorts

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[1]
START_WALL_S = 30.0  # the launcher's banner, or the flight's first seconds, on a busy machine
EXIT_WALL_S = 30.0  # the report's grace and the ordered stop


class Launcher:
    """``python -m tools.cli ARGS`` with its output in files; stopped (and its children) by PID."""

    def __init__(self, run_dir: Path, *args: str):
        self.out, self.err = run_dir / "launcher.out", run_dir / "launcher.err"
        with open(self.out, "w") as out, open(self.err, "w") as err:
            self.popen = subprocess.Popen([sys.executable, "-m", "tools.cli", *args], cwd=ROOT, stdout=out,
                                          stderr=err, stdin=subprocess.DEVNULL, start_new_session=True)
        self.children: dict[str, int] = {}

    def text(self) -> str:
        return self.out.read_text(errors="replace") + self.err.read_text(errors="replace")

    def wait_for(self, pattern: str, wall_s: float = START_WALL_S) -> re.Match:
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            if (found := re.search(pattern, self.text())) is not None:
                return found
            assert self.popen.poll() is None, f"the launcher exited early:\n{self.text()}"
            time.sleep(0.1)
        raise AssertionError(f"no {pattern!r} in the launcher's output:\n{self.text()}")

    def note_children(self) -> None:
        for name, pid in re.findall(r"started (\w+) \(pid (\d+)\)", self.text()):
            self.children[name] = int(pid)
        for name, pid in re.findall(r"(\w+) pid (\d+)", self.text()):
            self.children.setdefault(name, int(pid))

    def wait(self, wall_s: float = EXIT_WALL_S) -> int:
        return self.popen.wait(wall_s)

    def stop(self) -> None:
        """Whatever the test did: the launcher, then any child it left, by PID."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
            try:
                self.popen.wait(15.0)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait(5.0)
        for pid in self.children.values():
            if alive(pid):
                os.kill(pid, signal.SIGKILL)


def alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"  # a zombie has stopped
    except OSError:
        return False


def up(run_dir: Path, *mode: str) -> tuple[Launcher, StackPorts]:
    p = StackPorts.allocate()
    launcher = Launcher(run_dir, "up", *mode, "--sim-port", str(p.sim), "--gcs", f"{p.gcs_bind}:{p.gcs_remote}",
                        "--api", f"{p.api_bind}:{p.api_remote}", "--zenoh-port", str(p.zenoh),
                        "--out", str(run_dir / "up"))
    return launcher, p


def wait_ticking(ports: StackPorts) -> None:
    """The autopilot runs on the simulator's clock (so it has sensors to lose)."""
    gcs = Gcs(ports.gcs_remote)
    try:
        gcs.connect()
    finally:
        gcs.close()


@pytest.mark.parametrize(("mode", "reaction"), [((), "Simulator lost"),
                                                (("--lockstep",), r"Waiting for the simulator \(lockstep\)")])
def test_up_names_a_killed_simulator_shows_the_autopilots_reaction_and_exits_non_zero(run_dir, mode, reaction):
    launcher, ports = up(run_dir, *mode)
    try:
        launcher.wait_for("Ctrl-C stops")
        launcher.note_children()
        wait_ticking(ports)
        os.kill(launcher.children["sitl"], signal.SIGKILL)
        assert launcher.wait() == 1
        text = launcher.text()
        assert f"sitl (pid {launcher.children['sitl']}) stopped unexpectedly: killed by SIGKILL" in text
        assert "its log" in text and "simulator waiting for an autopilot" in text  # the tail of sitl.log
        assert re.search(r"autopilot meanwhile:\n(    .*\n)*.*" + reaction, text), text
        assert "then stopped: autopilot (exit 0)" in text
        assert not alive(launcher.children["autopilot"])
    finally:
        launcher.stop()


def test_sigterm_to_up_stops_everything_cleanly_with_exit_0(run_dir):
    launcher, _ = up(run_dir)
    try:
        launcher.wait_for("Ctrl-C stops")
        launcher.note_children()
        assert set(launcher.children) == {"sitl", "autopilot"}
        launcher.popen.send_signal(signal.SIGTERM)
        assert launcher.wait() == 0
        assert "quadpath up: stopped" in launcher.text() and "unexpectedly" not in launcher.text()
        assert not any(alive(pid) for pid in launcher.children.values())
    finally:
        launcher.stop()


def test_up_in_lockstep_under_a_ceiling_keeps_simulated_time_to_it(run_dir):
    """``up --lockstep --max-speed 1``: a lockstep stack a person can fly by hand (alone, the autopilot
    answers as fast as it computes: 20× real time here).  Simulated time as a ground station sees it
    (time_boot_ms) over 2 wall s."""
    launcher, ports = up(run_dir, "--lockstep", "--max-speed", "1")
    gcs = None
    try:
        launcher.wait_for("Ctrl-C stops")
        assert "quadpath up: lockstep, at most ×1," in launcher.text()
        gcs = Gcs(ports.gcs_remote)
        gcs.connect()
        gcs.pump(0.5)
        sim0, wall0 = gcs.sim_ms, time.monotonic()
        gcs.pump(2.0)
        sim_s, wall_s = (gcs.sim_ms - sim0) * 1e-3, time.monotonic() - wall0
        # a bound only a broken ceiling breaks (a slow machine runs below it); 5 %: a message's latency
        assert 0.0 < sim_s <= 1.05 * wall_s, (sim_s, wall_s)
    finally:
        if gcs is not None:
            gcs.close()
        launcher.stop()


def test_sigterm_to_fly_stops_the_flight_cleanly_with_exit_0(run_dir):
    launcher = Launcher(run_dir, "--log-level", "INFO", "fly", "--follower", "nlgl", "--path", "line",
                        "--out", str(run_dir / "fly"))
    try:
        launcher.wait_for(r"started guidance \(pid \d+\)")
        launcher.note_children()
        assert set(launcher.children) == {"sitl", "autopilot", "guidance"}
        launcher.popen.send_signal(signal.SIGTERM)
        assert launcher.wait() == 0
        text = launcher.text()
        assert "stopped on request" in text and "unexpectedly" not in text
        assert not any(alive(pid) for pid in launcher.children.values())
    finally:
        launcher.stop()


def truth_rows_on_disk(path: Path) -> int:
    try:
        return TruthLog.read(path).data.shape[0]
    except (OSError, ValueError):
        return 0


def test_fly_reports_a_killed_autopilot_and_the_simulator_keeps_a_complete_log_and_exits_0(run_dir):
    out = run_dir / "fly"
    launcher = Launcher(run_dir, "--log-level", "INFO", "fly", "--follower", "nlgl", "--path", "line",
                        "--out", str(out))
    try:
        launcher.wait_for(r"started guidance \(pid \d+\)")
        launcher.note_children()
        truth = out / "truth.bin"
        end = time.monotonic() + START_WALL_S
        while truth_rows_on_disk(truth) < 1000 and time.monotonic() < end:  # 4 s simulated: climbing
            assert launcher.popen.poll() is None, launcher.text()
            time.sleep(0.2)
        os.kill(launcher.children["autopilot"], signal.SIGKILL)
        assert launcher.wait() == 1
        text = launcher.text()
        assert f"autopilot (pid {launcher.children['autopilot']}) stopped unexpectedly: killed by SIGKILL" in text
        assert re.search(r"sitl meanwhile:\n(    .*\n)*.*autopilot lost: nothing from it .*; stepping stopped",
                         text), text
        assert re.search(r"then stopped: guidance \(.*\), sitl \(exit 0\)", text), text
        assert "NOT completed (autopilot (pid" in text

        log = TruthLog.read(truth)  # complete and readable to its last step
        summary = json.loads((out / "sitl.json").read_text())
        t = log["t"]
        assert len(t) == summary["truth_rows"] >= 1000
        assert np.allclose(np.diff(t), log.header["hil_period_us"] * 1e-6)
        assert t[-1] == pytest.approx(summary["sim_time_s"] - log.header["hil_period_us"] * 1e-6)
        assert not any(alive(pid) for pid in launcher.children.values())
    finally:
        launcher.stop()
