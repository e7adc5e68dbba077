"""``quadpath bench``'s bookkeeping, with the flights and the physics timing stood in for: rounds
interleave the physics alone with one flight per follower, each ratio is a flight's factor over its
own round's physics (measured before and after it), the medians and ranges come from those, and
``--signing-key`` signs every flight's stack."""

from __future__ import annotations

import json

import pytest

from tools import bench
from tools.cli import build_parser


def test_rounds_interleave_and_each_ratio_is_over_its_own_rounds_physics(tmp_path, monkeypatch, capsys):
    calls = []
    physics = iter([20.0, 30.0, 10.0, 14.0])  # round 1 before/after, round 2 before/after
    chain = {("nlgl", 0): 5.0, ("carrot", 0): 2.5, ("nlgl", 1): 3.6, ("carrot", 1): None}  # carrot fails in round 2

    def physics_alone_rtf():
        calls.append("physics")
        return next(physics)

    def fly(cfg, run_dir):
        r = int(run_dir.parent.name.removeprefix("round"))
        calls.append(cfg.follower)
        assert cfg.laps == 1 and cfg.signing_key == str((tmp_path / "k.key").resolve())
        rtf = chain[(cfg.follower, r)]
        if rtf is not None:  # each program's summary with its tick costs; a failed flight left none
            run_dir.mkdir(parents=True)
            ticks = 1000 * (r + 1)
            for name, busy_s in (("sitl", 0.2), ("autopilot", 0.3)):
                (run_dir / f"{name}.json").write_text(json.dumps(
                    {"tick_costs": {"ticks": ticks, "total_s": {"busy": busy_s * (r + 1)}}}))
        return {"completed": rtf is not None, "realtime_factor": rtf, "sim_time_s": 76.0}

    monkeypatch.setattr(bench, "physics_alone_rtf", physics_alone_rtf)
    monkeypatch.setattr(bench, "fly", fly)
    args = build_parser().parse_args(["bench", "--rounds", "2", "--followers", "nlgl", "carrot", "--out",
                                      str(tmp_path / "runs"), "--json", str(tmp_path / "b.json"),
                                      "--signing-key", str(tmp_path / "k.key")])
    assert bench.run_bench(args) == 1  # a flight that did not complete fails the bench
    assert calls == ["physics", "nlgl", "carrot", "physics"] * 2
    results = json.loads((tmp_path / "b.json").read_text())
    assert results["signed"] is True
    nlgl, carrot = results["followers"]["nlgl"], results["followers"]["carrot"]
    assert nlgl["ratio_range"] == pytest.approx([5.0 / 25.0, 3.6 / 12.0])  # 0.2 and 0.3
    assert nlgl["ratio"] == pytest.approx(0.25) and nlgl["chain_rtf"] == pytest.approx(4.3)
    assert nlgl["physics_rtf"] == pytest.approx(18.5)  # the median of 25 and 12
    assert carrot["ratio"] == pytest.approx(0.1) and carrot["ratio_range"] == pytest.approx([0.1, 0.1])
    # µs per tick from the programs' own counters: 0.2 s over 1000 ticks, 0.4 s over 2000
    assert nlgl["us_per_tick"] == {"sitl": {"busy": pytest.approx(200.0)}, "autopilot": {"busy": pytest.approx(300.0)}}
    assert carrot["us_per_tick"]["sitl"]["busy"] == pytest.approx(200.0)  # the failed round has none
    out = capsys.readouterr().out
    assert "signed" in out and "nlgl" in out


def test_unsigned_by_default(tmp_path, monkeypatch):
    seen = []
    monkeypatch.setattr(bench, "physics_alone_rtf", lambda: 25.0)
    monkeypatch.setattr(bench, "fly", lambda cfg, run_dir: seen.append(cfg.signing_key) or
                        {"completed": True, "realtime_factor": 5.0})  # and no summaries: no breakdown
    args = build_parser().parse_args(["bench", "--rounds", "1", "--followers", "nlgl", "--out", str(tmp_path),
                                      "--json", str(tmp_path / "b.json")])
    assert bench.run_bench(args) == 0 and seen == [None]
    results = json.loads((tmp_path / "b.json").read_text())
    assert results["signed"] is False and results["followers"]["nlgl"]["ratio"] == pytest.approx(0.2)
    assert results["followers"]["nlgl"]["us_per_tick"] == {}


def test_the_simulator_bound_is_its_physics_alone_over_its_own_loop(tmp_path, monkeypatch, capsys):
    """With physics alone at 40× (100 µs of a 4 ms step) and a simulator whose loop does 200 µs of its
    own work a tick (physics 120, sensors 50, send 30) besides 300 µs waiting for the autopilot, an
    autopilot taking no time would give a chain of 4000 / 200 = 20×: the ratio can reach 0.5, no more."""
    monkeypatch.setattr(bench, "physics_alone_rtf", lambda: 40.0)

    def fly(cfg, run_dir):
        run_dir.mkdir(parents=True)
        ticks = 1000
        (run_dir / "sitl.json").write_text(json.dumps(
            {"sim_time_s": 4.0, "hil_steps": ticks,
             "tick_costs": {"ticks": ticks, "total_s": {"physics": 0.12, "sensors": 0.05, "send": 0.03,
                                                         "wait": 0.3}}}))
        return {"completed": True, "realtime_factor": 8.0}

    monkeypatch.setattr(bench, "fly", fly)
    args = build_parser().parse_args(["bench", "--rounds", "1", "--followers", "nlgl", "--out", str(tmp_path),
                                      "--json", str(tmp_path / "b.json")])
    assert bench.run_bench(args) == 0
    nlgl = json.loads((tmp_path / "b.json").read_text())["followers"]["nlgl"]
    assert nlgl["ratio"] == pytest.approx(0.2) and nlgl["simulator_bound"] == pytest.approx(0.5)
    row = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("nlgl "))
    assert row.split()[-1] == "0.50"  # the table's last column
    assert bench.simulator_bound({}, 4000.0, 40.0) is None  # no summary: no bound
