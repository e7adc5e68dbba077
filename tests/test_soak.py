"""Five simulated minutes of the soak (``quadpath bench --soak``, tools/soak.py; the benchmark flies
an hour): memory flat in every process, no lockstep answer missed, the truth log complete.

The costliest test of the suite (about two wall minutes): deselect it with ``-m "not soak"``.

The memory bound, per process, over the laps after a minute of warm-up (about 3.8 simulated
minutes, 57 000 HIL steps): less than MAX_GROWTH_MB and MAX_GROWTH_PERCENT.  What may grow is small
and known — Python's allocator takes memory in arenas of up to 1 MB (the guidance's per-call costs
live in a constant-size histogram, ``ComputeTally``; a list of them grew 0.4 MB here) — while a
leak of one small object (a float with its list slot, ~90 B) per HIL step would grow 5 MB, and of
anything per datagram more.  Measured on the 2-core machine: 0.05 MB (the guidance), 0 (sitl, autopilot)."""

from __future__ import annotations

import json

import pytest

from tools.soak import soak_flight, soak_verdict

pytestmark = [pytest.mark.integration, pytest.mark.soak]

SIM_MINUTES = 5.0
MAX_GROWTH_MB = 5.0
MAX_GROWTH_PERCENT = 5.0
PROCESSES = {"sitl", "autopilot", "guidance"}


@pytest.mark.timeout(900)  # ~2 wall minutes alone, more beside another worker
def test_five_simulated_minutes_keep_memory_flat_lockstep_whole_and_the_log_complete(tmp_path):
    result = soak_flight(SIM_MINUTES, tmp_path / "soak")
    (tmp_path / "soak.json").write_text(json.dumps(result, indent=2))  # for a post-mortem
    assert soak_verdict(result) == []
    assert result["sim_time_s"] >= 0.9 * SIM_MINUTES * 60.0
    assert set(result["memory"]) == PROCESSES
    for name, m in result["memory"].items():
        assert m["end_sim_s"] - m["warm_sim_s"] > 0.6 * SIM_MINUTES * 60.0, (name, m)  # most of the flight
        assert m["growth_mb"] < MAX_GROWTH_MB and m["growth_percent"] < MAX_GROWTH_PERCENT, (name, m)
