"""The ``quadpath_stack`` fixture keeps its promises in a test of its own: its waits read simulated time,
a wait that cannot succeed fails in simulated time, and everything it started is stopped when the test
fails (run as an inner pytest session, so the failure is real)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import guidance

pytestmark = pytest.mark.integration

ROOT = Path(guidance.__file__).resolve().parents[1]

CONFTEST = '''
from tools import pytest_plugin

def pytest_configure(config):
    pm = config.pluginmanager
    if not (pm.has_plugin("quadpath") or pm.is_registered(pytest_plugin)):
        pm.register(pytest_plugin, "quadpath")
'''

INNER_TEST = '''
import json, os
from pathlib import Path

import pytest


def test_a_failing_test_with_a_stack(quadpath_stack):
    stack = quadpath_stack(lockstep=False, speed=1.0)
    Path(os.environ["QP_PIDS_FILE"]).write_text(json.dumps(stack.pids))
    t = stack.wait_sim(0.5)
    assert t >= 0.5 and stack.sim_time >= t and stack.truth["on_ground"] is True
    assert stack.wait_disarmed(timeout_sim_s=5.0)["armed"] is False
    assert stack.api_url == f"udpin://127.0.0.1:{stack.api_port}"
    assert stack.gcs_pymavlink == f"udpin:127.0.0.1:{stack.gcs_port}"
    with pytest.raises(AssertionError, match="armed: not within 1 s of simulated time"):
        stack.wait_armed(timeout_sim_s=1.0)  # nobody arms it
    assert stack.truth_log()["t"][0] == 0.0
    assert False, "failing on purpose, with the stack up"
'''


def alive(pid: int) -> bool:
    try:
        status = Path("/proc", str(pid), "status").read_text()
    except OSError:
        return False
    return "zombie" not in status


def test_waits_and_teardown_when_the_test_fails(tmp_path):
    inner = tmp_path / "inner"
    inner.mkdir()
    (inner / "conftest.py").write_text(CONFTEST)
    (inner / "test_inner.py").write_text(INNER_TEST)
    pids_file = tmp_path / "pids.json"
    env = dict(os.environ, PYTHONPATH=str(ROOT), QP_PIDS_FILE=str(pids_file))
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--rootdir", str(inner),
                           "--basetemp", str(tmp_path / "basetemp"), str(inner)], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert done.returncode == 1, done.stdout[-4000:] + done.stderr[-2000:]
    assert "failing on purpose, with the stack up" in done.stdout, done.stdout[-4000:]
    assert "1 failed" in done.stdout
    pids = json.loads(pids_file.read_text())
    assert set(pids) == {"sitl", "autopilot"}
    assert [name for name, pid in pids.items() if alive(pid)] == []
