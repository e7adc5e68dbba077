"""A plugin follower that goes wrong ends the flight safely, end to end (issue 7 §1): it raises, returns
NaN, returns the wrong record, or hangs past ``--follower-timeout``.  Each time the guidance says why
(log, STATUSTEXT, the record's ``failure``), holds, leaves lockstep and exits non-zero; the autopilot's
offboard-loss failsafe lands and disarms the vehicle; no process is left running.  And misuse of the
parameters is refused before anything starts (exit 2, one clear line)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from quadpath_interfaces.truth import TruthLog
from tests.mavlink_gcs import gcs_statustexts
from tools.cli import main as quadpath
from tools.flight import FlightConfig, fly

#: a short, low line: a couple of seconds of following, then the failsafe lands from 2 m
SHORT_LINE = {"start": [0.0, 0.0, 2.0], "length_m": 4.0}


def processes_mentioning(folder: Path) -> list[int]:
    """PIDs of live processes whose command line names ``folder`` (the stack's run folder)."""
    needle = str(folder)
    found = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            cmdline = Path("/proc", entry, "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            state = next((line for line in Path("/proc", entry, "status").read_text().splitlines()
                          if line.startswith("State:")), "")
        except OSError:
            continue
        if needle in cmdline and "zombie" not in state:
            found.append(int(entry))
    return found


def check_failed_safely(m: dict, run_dir: Path, why: str) -> None:
    assert m["completed"] is False
    assert m["guidance_exit_code"] == 1
    failure = m["failure"] or ""
    assert failure.startswith("follow: ") and why in failure, failure
    assert m["events_s"].get("follow") is not None  # it was following when it failed
    guidance_log = (run_dir / "guidance.log").read_text()
    assert why in guidance_log
    said = gcs_statustexts(run_dir / "gcs.tlog")  # the autopilot forwards the guidance's STATUSTEXT
    assert any(t.startswith("Guidance: ") and why[:40] in t for t in said), said
    autopilot_log = (run_dir / "autopilot.log").read_text().lower()
    assert "offboard lost" in autopilot_log, autopilot_log[-2000:]
    truth = TruthLog.read(run_dir / "truth.bin")
    assert -truth["down"].min() > 1.5  # it was in the air ...
    assert truth["armed"][-1] == 0.0 and truth["on_ground"][-1] == 1.0  # ... and ends landed, disarmed
    assert processes_mentioning(run_dir) == []


@pytest.mark.integration
@pytest.mark.parametrize("follower, why", [
    ("tests.plugins.faulty:ReturnsNan", "faulty-nan.update() returned a non-finite setpoint"),
    ("tests.plugins.faulty:WrongType", "faulty-wrong-type.update() returned PositionYaw, expected VelocityAltitudeYaw"),
    ("tests.plugins.faulty:Hangs", "faulty-hangs.update() hung: no return within 0.5 s"),
], ids=["nan", "wrong-type", "hangs"])
def test_a_faulty_follower_ends_the_flight_safely(follower, why, run_dir):
    # a hover finish ends the run with a flight that is over; a failed one leaves lockstep without
    # saying so, and the autopilot's failsafe lands the vehicle all the same
    cfg = FlightConfig(follower=follower, path="line", laps=1, path_set=dict(SHORT_LINE), start="hover",
                       finish="hover", follower_timeout_s=0.5, gcs_streams=False)
    m = fly(cfg, run_dir)
    check_failed_safely(m, run_dir, why)


@pytest.mark.integration
def test_quadpath_fly_exits_non_zero_when_the_follower_raises(run_dir, capsys):
    out = run_dir / "metrics.json"
    code = quadpath(["fly", "--follower", "tests.plugins.faulty:Raises", "--path", "line",
                     "--path-set", "start=[0, 0, 2]", "--path-set", "length_m=4", "--quiet-gcs",
                     "--json", str(out), "--out", str(run_dir)])
    assert code == 1
    m = json.loads(out.read_text())
    check_failed_safely(m, run_dir, "faulty-raises.update() raised ValueError: deliberate fault")
    assert "NOT completed" in capsys.readouterr().out


@pytest.mark.parametrize("args, words", [
    (["--follower", "nlgl", "--set", "lookahed_m=1"],
     ["unknown parameter 'lookahed_m'", "accepted:", "lookahead_m", "v_path_mps"]),
    (["--follower", "tests.plugins.faulty:Hangs", "--set", "sleep=1"],
     ["unknown parameter 'sleep'", "accepted: after_s, sleep_s, rate_hz"]),
    (["--path", "circle", "--path-set", "radius_m=-1"], ["radius_m", "-1", "must be greater than 0 m"]),
    (["--path", "circle", "--path-set", "radius=3"], ["unknown parameter 'radius'", "radius_m"]),
], ids=["follower-key", "plugin-key", "path-range", "path-key"])
def test_bad_parameters_exit_2_before_anything_starts(args, words, tmp_path, capsys):
    code = quadpath(["fly", *args, "--out", str(tmp_path / "run")])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for word in words:
        assert word in err, err
    assert not (tmp_path / "run").exists()  # refused before any process or folder


def test_bench_refuses_an_unknown_follower_before_flying(tmp_path, capsys):
    code = quadpath(["bench", "--followers", "nlgl", "bs", "--out", str(tmp_path / "bench")])
    assert code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown follower 'bs'" in err and "backstepping" in err, err
    assert not (tmp_path / "bench").exists()
