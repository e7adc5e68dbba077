"""Table 6's computational effort replays a follower on the states of a measured lap (tools.bench.Replay).
A campaign's stack flies run after run: its truth log is on the stack's clock (the second run starts
where the first ended), its track on the run's own clock from the reset.  The replay must take the
lap's states on the run's clock: on the stack's, a warm stack's second run found no rows at all and
``quadpath experiment all`` stopped there (IndexError)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from guidance.registry import build_path
from quadpath_interfaces.flight_record import FlightRecord
from quadpath_interfaces.truth import COLUMNS, TruthLogWriter
from tools.bench import Replay

STACK_START_S = 91.908  # where the first run of the stack ended
STEP_S = 0.004


def hover_row(t: float) -> tuple:
    row = dict.fromkeys(COLUMNS, 0.0)
    row.update(t=t, north=3.0, down=-1.0, armed=1.0)  # hovering at the helix's start, 1 m up
    return tuple(row[c] for c in COLUMNS)


@pytest.mark.parametrize("start_s", [0.0, STACK_START_S])
def test_the_replay_takes_the_laps_states_on_the_runs_own_clock(tmp_path, start_s):
    writer = TruthLogWriter(tmp_path / "truth.bin", {"start_time_s": start_s})
    for k in range(2501):  # 10 s of the run, on the stack's clock
        writer.append(hover_row(round(start_s + k * STEP_S, 6)))
    writer.close()
    course = build_path("helix").for_laps(1)
    record = FlightRecord(follower="nlgl", path="helix", path_spec=course.spec(), lap_gamma=2 * math.pi,
                          rate_hz=50.0, lockstep=True, phase="done", events={"follow": start_s + 1.0})
    track_t = np.arange(250, 2251) * STEP_S  # the lap the metrics measured: run time 1 s to 9 s
    outcome = SimpleNamespace(job=SimpleNamespace(run_dir=tmp_path, follower="nlgl", airframe="table5"),
                              record=record, track=SimpleNamespace(t=track_t))
    replay = Replay.of(outcome, 0, len(track_t))
    times = [s.t for s in replay.states]
    assert times[0] == pytest.approx(1.0) and times[-1] == pytest.approx(9.0)
    assert len(times) == 401 and np.allclose(np.diff(times), 0.02)  # at the follower's 50 Hz
    assert replay.states[0].x == pytest.approx(3.0) and replay.states[0].z == pytest.approx(1.0)  # paper frame: z up
    assert replay.us_per_call() > 0.0
