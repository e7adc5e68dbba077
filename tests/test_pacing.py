"""The simulator's wall-clock pace (sitl.pacing.Pacer): real time catches a stall up, a lockstep ceiling
does not; and a lockstep flight under a ceiling (``quadpath fly --max-speed``) is the same flight, to the
bit, and never faster than its ceiling."""

from __future__ import annotations

import dataclasses
import json

import pytest

from sitl.pacing import Pacer
from tools.flight import FlightConfig, fly

PERIOD_S = 0.004  # one HIL step


class FakeClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def step_times(pacer: Pacer, clock: FakeClock, steps: int, work_s, stall_at: int | None = None,
               stall_s: float = 0.0) -> list[float]:
    """Wall times at which ``steps`` steps are taken: each waits out its delay, then computes ``work_s``."""
    taken, t = [], 0.0
    pacer.restart(t)
    for k in range(steps):
        clock.now += max(pacer.delay(t), 0.0)
        pacer.taking(t)
        taken.append(clock.now)
        clock.now += work_s + (stall_s if k == stall_at else 0.0)
        t += PERIOD_S
    return taken


@pytest.mark.parametrize("catch_up", [True, False])
def test_a_fast_chain_is_held_to_the_factor(catch_up):
    clock = FakeClock()
    taken = step_times(Pacer(2.0, PERIOD_S, catch_up, clock), clock, 101, work_s=0.0005)
    # 100 steps of 4 ms at 2× real time: 200 ms of wall, each step 2 ms after the one before
    assert taken[-1] - taken[0] == pytest.approx(0.2)
    assert all(b - a == pytest.approx(0.002) for a, b in zip(taken, taken[1:]))


def test_a_slow_chain_is_not_held_at_all():
    clock = FakeClock()
    taken = step_times(Pacer(2.0, PERIOD_S, False, clock), clock, 11, work_s=0.003)  # slower than 2 ms a step
    assert all(b - a == pytest.approx(0.003) for a, b in zip(taken, taken[1:]))


def test_real_time_makes_up_for_a_stall_and_a_ceiling_does_not():
    real_time, ceiling = FakeClock(), FakeClock()
    caught_up = step_times(Pacer(1.0, PERIOD_S, True, real_time), real_time, 60, 0.001, stall_at=9, stall_s=0.1)
    let_go = step_times(Pacer(1.0, PERIOD_S, False, ceiling), ceiling, 60, 0.001, stall_at=9, stall_s=0.1)
    gaps = [b - a for a, b in zip(caught_up, caught_up[1:])]
    # real time: after the 101 ms step, steps 1 ms apart (as fast as they compute) until back on schedule
    assert gaps[9] == pytest.approx(0.101) and gaps[10] == pytest.approx(0.001)
    assert caught_up[59] - caught_up[0] == pytest.approx(59 * PERIOD_S)  # every step at its moment again
    # the ceiling: every step at least 4 ms after the one before, the schedule starting again after the stall
    gaps = [b - a for a, b in zip(let_go, let_go[1:])]
    assert gaps[9] == pytest.approx(0.101) and min(gaps) == pytest.approx(PERIOD_S)
    assert let_go[59] - let_go[0] == pytest.approx(58 * PERIOD_S + 0.101)


def test_a_ceiling_keeps_its_average_through_late_wake_ups():
    """A sleep overshoots (select wakes ~0.1 ms late): within a step's slack the schedule keeps its origin,
    so the average rate is the factor, not a little below it."""
    clock = FakeClock()
    pacer = Pacer(4.0, PERIOD_S, False, clock)
    pacer.restart(0.0)
    t, first = 0.0, None
    for _ in range(1001):
        if (delay := pacer.delay(t)) > 0:
            clock.now += delay + 0.0001  # woken late
        pacer.taking(t)
        first = clock.now if first is None else first
        clock.now += 0.0002
        t += PERIOD_S
    assert (clock.now - 0.0002 - first) == pytest.approx(1000 * PERIOD_S / 4.0, abs=0.0002)


def test_a_pace_is_a_positive_factor():
    with pytest.raises(ValueError, match="positive"):
        Pacer(0.0, PERIOD_S, False)


@pytest.mark.integration
def test_a_lockstep_flight_under_a_ceiling_is_the_same_flight_and_no_faster(tmp_path):
    cfg = FlightConfig(follower="nlgl", laps=0.05, start="hover", finish="hover", gcs_streams=False)
    free = fly(cfg, tmp_path / "free")
    capped = fly(dataclasses.replace(cfg, max_speed=2.0), tmp_path / "capped")
    assert free["completed"] and capped["completed"], (free.get("failure"), capped.get("failure"))
    assert (tmp_path / "free" / "truth.bin").read_bytes() == (tmp_path / "capped" / "truth.bin").read_bytes()
    sitl = json.loads((tmp_path / "capped" / "sitl.json").read_text())
    # a bound only a broken ceiling can break: a slow machine flies below it anyway
    assert sitl["realtime_factor"] <= 2.0 * 1.01, sitl


@pytest.mark.parametrize(("argv", "why"), [
    (["--max-speed", "2", "--realtime"], "--realtime takes --speed"),
    (["--max-speed", "0"], "must be positive"),
])
def test_quadpath_fly_refuses_a_ceiling_it_cannot_keep(argv, why, tmp_path, capsys):
    from tools.cli import main

    run = tmp_path / "run"
    assert main(["fly", *argv, "--out", str(run)]) == 2
    err = capsys.readouterr().err.strip()
    assert why in err and "\n" not in err
    assert not run.exists()


@pytest.mark.parametrize("argv", [["--max-speed", "1"], ["--lockstep", "--max-speed", "-1"]])
def test_quadpath_up_refuses_a_ceiling_outside_lockstep(argv, tmp_path, capsys):
    from tools.cli import main

    assert main(["up", *argv, "--out", str(tmp_path / "up")]) == 2
    assert "--max-speed is a positive ceiling for --lockstep" in capsys.readouterr().err
    assert not (tmp_path / "up").exists()


def test_the_simulator_refuses_a_ceiling_in_real_time(capsys):
    from sitl.__main__ import parse_args

    with pytest.raises(SystemExit) as exit_:
        parse_args(["--realtime", "--max-speed", "2"])
    assert exit_.value.code == 2 and "--max-speed" in capsys.readouterr().err
