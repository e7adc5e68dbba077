"""Campaign files (``quadpath campaign FILE.toml``, tools.sweep): grids expand to the runs they
describe, each run's key is its configuration's and nothing else, bad files are refused in one line."""

from __future__ import annotations

import json
import math

import pytest

from quadpath_interfaces.airframe import airframe_path
from tools.sweep import DETERMINISTIC, SweepError, load_sweep, run_key

BASE = """
[campaign]
name = "t"
duration_s = 5.0

[sweep]
followers = ["nlgl", "carrot", "feedback-linearisation"]
paths = ["helix", "circle"]
winds = ["none", "paper"]
seeds = [1, 2, 3]

[params.nlgl]
lookahead_m = [0.5, 0.8]
rate_hz = 50.0

[path_params.circle]
radius_m = [3.0, 4.0]
"""


def write(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_the_grid_expands_to_every_combination_and_seeds_only_what_is_random(tmp_path):
    runs = load_sweep(write(tmp_path, BASE)).runs()
    # per follower and path (variant): wind none once (nothing random) + paper × 3 seeds = 4 runs
    # nlgl: 2 lookaheads × (helix + 2 circles) × 4;  carrot and FL: 1 × 3 × 4 each
    assert len(runs) == 2 * 3 * 4 + 3 * 4 + 3 * 4 == 48
    assert all(r.seed == 0 for r in runs if (r.wind, r.sensors) == DETERMINISTIC)
    assert sorted({r.seed for r in runs if r.wind == "paper"}) == [1, 2, 3]
    nlgl = [r for r in runs if r.follower == "nlgl"]
    assert {json.dumps(r.params, sort_keys=True) for r in nlgl} == {
        '{"lookahead_m": 0.5, "rate_hz": 50.0}', '{"lookahead_m": 0.8, "rate_hz": 50.0}'}
    circles = [r for r in runs if r.path == "circle"]
    assert {r.path_params["radius_m"] for r in circles} == {3.0, 4.0}
    radii = {r.path_params["radius_m"]: r.spec.path["params"]["radius_m"] for r in circles if r.spec}
    assert radii == {3.0: 3.0, 4.0: 4.0}  # the course flown is the one asked for
    # Feedback Linearisation refuses a circle (a helix about z only): refused rows, nothing to fly
    refused = [r for r in runs if r.spec is None]
    assert {(r.follower, r.path) for r in refused} == {("feedback-linearisation", "circle")}
    assert len(refused) == 2 * 4 and all("helix" in r.refusal for r in refused)
    assert len({r.key for r in runs}) == len(runs) and len({r.name for r in runs}) == len(runs)


def test_a_run_starts_in_hover_at_its_course_start_facing_along_it(tmp_path):
    text = BASE.replace('seeds = [1, 2, 3]', 'seeds = [1]\nstart_offsets_m = [[0, 0, 0], [0.5, 0, -1]]')
    runs = [r for r in load_sweep(write(tmp_path, text)).runs() if r.spec and r.path == "helix"]
    at_start = next(r for r in runs if r.start_offset_m == (0.0, 0.0, 0.0))
    # the helix (eq. 44) starts at (3, 0, 3) paper frame: NED (3, -0, -3), heading +y paper = -90° NED
    assert at_start.spec.position_ned == pytest.approx((3.0, 0.0, -3.0), abs=1e-12)
    assert at_start.spec.yaw_deg == pytest.approx(-90.0)
    offset = next(r for r in runs if r.start_offset_m == (0.5, 0.0, -1.0) and r.follower == at_start.follower
                  and r.params == at_start.params and r.wind == at_start.wind)
    assert offset.spec.position_ned == pytest.approx((3.5, 0.0, -2.0), abs=1e-12)  # z up 1 m lower: down -2
    assert offset.key != at_start.key
    assert at_start.spec.duration_s == 5.0


def test_keys_are_the_configuration_whatever_the_order_in_the_file(tmp_path):
    shuffled = BASE.replace('followers = ["nlgl", "carrot", "feedback-linearisation"]',
                            'followers = ["feedback-linearisation", "nlgl", "carrot"]') \
                   .replace('winds = ["none", "paper"]', 'winds = ["paper", "none"]') \
                   .replace('lookahead_m = [0.5, 0.8]\nrate_hz = 50.0', 'rate_hz = 50.0\nlookahead_m = [0.8, 0.5]')
    a = {r.key: r.name for r in load_sweep(write(tmp_path, BASE, "a.toml")).runs()}
    b = {r.key: r.name for r in load_sweep(write(tmp_path, shuffled, "b.toml")).runs()}
    assert a == b
    # a changed value changes the keys of the runs that have it, and only those
    changed = {r.key for r in load_sweep(write(tmp_path, BASE.replace("[0.5, 0.8]", "[0.5, 0.81]"), "c.toml")).runs()}
    assert len(set(a) - changed) == 12 and len(changed - set(a)) == 12  # the 0.8 runs: 3 paths × 4
    # the key is the SHA-256 of the canonical JSON: key order and spacing do not matter
    assert run_key({"b": 1.0, "a": [1, 2]}) == run_key({"a": [1, 2], "b": 1.0}) != run_key({"a": [2, 1], "b": 1.0})


def test_an_edited_airframe_file_is_another_configuration(tmp_path):
    custom = tmp_path / "mine.toml"
    custom.write_text(airframe_path("table5").read_text())
    text = BASE.replace('[sweep]', f'[sweep]\nairframes = ["{custom}"]')
    before = {r.key for r in load_sweep(write(tmp_path, text)).runs()}
    assert before == {r.key for r in load_sweep(write(tmp_path, text)).runs()}
    custom.write_text(custom.read_text() + "\n# edited\n")
    assert before.isdisjoint({r.key for r in load_sweep(write(tmp_path, text)).runs()})


def test_the_default_duration_is_the_course_at_the_slowest_speed(tmp_path):
    text = BASE.replace("duration_s = 5.0", "laps = 1.0")
    run = next(r for r in load_sweep(write(tmp_path, text)).runs() if r.path == "helix" and r.spec)
    # one helix lap: 2π √(3² + 1²) m at 0.42 m/s, plus 3 s
    assert run.spec.duration_s == pytest.approx(2 * math.pi * math.sqrt(10.0) / 0.42 + 3.0, rel=1e-3)


@pytest.mark.parametrize("change,message", [
    (("[sweep]", "[swep]"), "unknown section [swep]"),
    (("seeds =", "sedes ="), "unknown key 'sedes' in [sweep]"),
    (('followers = ["nlgl", "carrot", "feedback-linearisation"]', 'followers = ["nlgl", "nope"]'),
     "follower 'nope'"),
    (('winds = ["none", "paper"]', 'winds = ["gale"]'), "bad wind"),
    (("lookahead_m = [0.5, 0.8]", "lookahead = [0.5]"), "[params.nlgl]"),
    (("lookahead_m = [0.5, 0.8]", "lookahead_m = [-1.0]"), "[params.nlgl]"),
    (("[params.nlgl]", "[params.mpc]"), "'mpc' is not in [sweep] followers"),
    (("radius_m = [3.0, 4.0]", "radius = [3.0]"), "path 'circle'"),
    (("seeds = [1, 2, 3]", "seeds = [1, 1]"), "lists a value twice"),
    (("seeds = [1, 2, 3]", 'seeds = ["one"]'), "seeds must be whole numbers"),
    (("duration_s = 5.0", "duration_s = -5.0"), "duration_s must be a positive number"),
    (('followers = ["nlgl", "carrot", "feedback-linearisation"]', 'followers = []'), "followers is empty"),
    (("duration_s = 5.0", "duration_s = = 5.0"), "not TOML"),
])
def test_bad_files_are_refused_in_one_clear_line(tmp_path, change, message):
    path = write(tmp_path, BASE.replace(*change))
    with pytest.raises(SweepError) as caught:
        load_sweep(path)
    assert message in str(caught.value) and str(path) in str(caught.value)
    assert "\n" not in str(caught.value).strip()


def test_a_missing_followers_list_and_a_missing_file(tmp_path):
    with pytest.raises(SweepError, match="needs followers"):
        load_sweep(write(tmp_path, "[sweep]\npaths = ['helix']\n"))
    with pytest.raises(SweepError, match="cannot read it"):
        load_sweep(tmp_path / "absent.toml")


def test_the_example_campaign_parses(tmp_path):
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "campaign.toml"
    runs = load_sweep(example).runs()
    assert runs and all(r.spec is not None or r.refusal for r in runs)
