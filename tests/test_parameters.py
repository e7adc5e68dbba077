"""Declared parameters (guidance.parameters) and the registry's meta-rule: every follower and every
path — quadpath's and any installed plugin's — refuses a key it does not declare."""

from __future__ import annotations

import math

import numpy as np
import pytest

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from guidance.followers.base import FollowerParameterError
from guidance.parameters import REQUIRED, Param, ParameterError, read_params_file, resolve, schema_of
from guidance.paths import Helix
from guidance.registry import (
    FOLLOWER_GROUP,
    PATH_GROUP,
    RegistryError,
    build_path,
    entries,
    follower_class,
    make_follower,
)
from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.flight_record import ComputeSummary, ComputeTally, FlightRecord, PathSpec

SCHEMA = (Param("gain", 1.0, above=0.0, maximum=10.0), Param("mode", "fast", choices=("fast", "slow")),
          Param("count", 3, minimum=1), Param("on", True), Param("points", [[0.0, 0.0, 1.0]], kind="points"))


def test_values_convert_from_text_and_toml():
    out = resolve(SCHEMA, {"gain": "2.5", "mode": "SLOW", "count": "4", "on": "no", "points": "[[1, 2, 3]]"}, "x")
    assert out == {"gain": 2.5, "mode": "slow", "count": 4, "on": False, "points": [[1.0, 2.0, 3.0]]}
    assert resolve(SCHEMA, {}, "x")["gain"] == 1.0  # the declared default


@pytest.mark.parametrize("given,match", [
    ({"gian": 2.0}, "unknown parameter 'gian' \\(accepted: gain, mode, count, on, points\\)"),
    ({"gain": 0.0}, "must be greater than 0"),
    ({"gain": 11}, "above its maximum 10"),
    ({"gain": "fast"}, "is not a number"),
    ({"gain": "inf"}, "must be finite"),
    ({"mode": "medium"}, "must be one of fast, slow"),
    ({"count": 2.5}, "whole number"),
    ({"on": "perhaps"}, "true or false"),
    ({"points": [[1, 2]]}, "each point is"),
])
def test_bad_values_are_refused_with_the_key_named(given, match):
    with pytest.raises(ParameterError, match=match):
        resolve(SCHEMA, given, "x")


def test_a_required_parameter_without_value_is_named():
    with pytest.raises(ParameterError, match="'k' has no value"):
        resolve((Param("k"),), {}, "x")
    assert Param("k").default is REQUIRED


def test_a_callables_signature_declares_its_parameters():
    def make(size=3.0, height=2, name="a", flat=False):
        return size

    schema = {p.name: p for p in schema_of(make)}
    assert set(schema) == {"size", "height", "name", "flat"}
    assert resolve(schema.values(), {"size": "4"}, "make") == {"size": 4.0, "height": 2, "name": "a", "flat": False}
    with pytest.raises(ParameterError, match="unknown parameter 'sise'"):
        resolve(schema.values(), {"sise": 4}, "make")


def test_parameter_files(tmp_path):
    flat = tmp_path / "flat.toml"
    flat.write_text("lookahead_m = 0.7\n")
    tables = tmp_path / "tables.toml"
    tables.write_text("[common]\nv_path_mps = 0.4\n[nlgl]\nlookahead_m = 0.8\n[carrot]\ncarrot_arc_m = 1.0\n")
    assert read_params_file(flat, "nlgl") == {"lookahead_m": 0.7}
    assert read_params_file(tables, "nlgl") == {"v_path_mps": 0.4, "lookahead_m": 0.8}
    bad = tmp_path / "bad.toml"
    bad.write_text("lookahead_m = \n")
    with pytest.raises(ParameterError, match="not valid TOML"):
        read_params_file(bad, "nlgl")


def test_the_built_in_defaults_are_table4():
    nlgl = follower_class("nlgl").resolve_params({})
    assert (nlgl["lookahead_m"], nlgl["v_path_mps"], nlgl["rate_hz"]) == (0.59, 0.5, 50.0)
    bs = follower_class("backstepping").resolve_params({})
    assert (bs["k1"], bs["k_gamma"], bs["rate_hz"]) == (2.0, 50.0, 250.0) and math.isnan(bs["initial_gamma_dot"])


def test_table4_holds_no_key_its_follower_does_not_declare():
    """A typo in the defaults file must not sit there unused."""
    from guidance.followers.table4 import PARAMS_FILE

    for name in ("nlgl", "carrot", "backstepping", "feedback-linearisation"):
        cls = follower_class(name)
        declared = {p.name for p in cls.schema()}
        assert read_params_file(PARAMS_FILE, None) == {}  # no top-level keys
        data = tomllib.loads(PARAMS_FILE.read_text())
        assert set(data[name]) <= declared, set(data[name]) - declared
        assert set(data["common"]) <= declared


# --- the meta-rule, over everything registered ---------------------------------------------------------
def refuses_an_unknown_key(make) -> bool:
    """``make(params)`` builds a follower or path; True if it refuses a key nobody declared."""
    try:
        make({"no_such_key": 1.0})
    except ParameterError as exc:
        return "no_such_key" in str(exc)
    return False


@pytest.mark.parametrize("name", sorted(entries(FOLLOWER_GROUP)))
def test_every_registered_follower_refuses_unknown_parameters(name):
    cls = follower_class(name)
    assert refuses_an_unknown_key(lambda p: cls(Helix(), p, load_airframe()))
    assert refuses_an_unknown_key(lambda p: make_follower(name, Helix(), p, load_airframe()))
    with pytest.raises(FollowerParameterError, match="unknown parameter 'no_such_key'"):
        cls(Helix(), {"no_such_key": 1.0}, load_airframe())
    assert all(p.doc for p in cls.schema()), f"{name}: every parameter says what it is"


@pytest.mark.parametrize("name", sorted(entries(PATH_GROUP)))
def test_every_registered_path_refuses_unknown_parameters(name):
    assert refuses_an_unknown_key(lambda p: build_path(name, p))


def test_the_meta_rule_catches_a_follower_that_swallows_keys():
    """The guard itself: a follower that drops what it does not know would pass silently without it."""
    base = follower_class("nlgl")

    class Swallower(base):
        def __init__(self, path, params, airframe):
            super().__init__(path, {k: v for k, v in params.items() if k != "no_such_key"}, airframe)

    assert not refuses_an_unknown_key(lambda p: Swallower(Helix(), p, load_airframe()))
    assert not refuses_an_unknown_key(lambda p: None)  # a path function that ignores its input


def make_a_number(x=1.0):
    return x


def test_references_that_name_nothing_are_refused():
    with pytest.raises(RegistryError, match="unknown follower 'nlg'.*registered: .*nlgl"):
        follower_class("nlg")
    with pytest.raises(RegistryError, match="cannot import"):
        follower_class("no_such_module:Thing")
    with pytest.raises(RegistryError, match="not a subclass"):
        follower_class("math:pi")
    with pytest.raises(RegistryError, match="returned float, not a guidance.api.Path"):
        build_path("tests.test_parameters:make_a_number", {"x": 4.0})
    assert follower_class("guidance.followers.nlgl:Nlgl") is follower_class("nlgl")


def test_the_compute_tally_gives_the_exact_summary_to_half_a_percent_in_constant_memory():
    """The guidance's per-call costs: count, mean and max exact; median and p99 within 0.5 % of the
    sorted list's (the same ranks); a few hundred counters for any number of calls."""
    rng = np.random.default_rng(5)
    costs = [int(v) for v in rng.lognormal(math.log(250_000), 0.4, 200_000)] + [1, 40_000_000]
    tally = ComputeTally()
    for ns in costs:
        tally.add(ns)
    exact, approx = ComputeSummary.of(costs), ComputeSummary.of_tally(tally)
    assert approx.calls == exact.calls == len(costs)
    assert approx.mean_us == pytest.approx(exact.mean_us, rel=1e-12)
    assert approx.max_us == exact.max_us == 40_000.0
    assert approx.median_us == pytest.approx(exact.median_us, rel=0.005)
    assert approx.p99_us == pytest.approx(exact.p99_us, rel=0.005)
    assert len(tally.bins) < 1000  # 1 ns .. 40 ms is 1760 bins of 1 %; what was seen is far fewer
    assert ComputeSummary.of_tally(ComputeTally()) == ComputeSummary()


def test_the_flight_record_round_trips(tmp_path):
    record = FlightRecord(follower="nlgl", path="helix", path_spec=Helix().for_laps(2).spec(), lap_gamma=2 * math.pi,
                          rate_hz=50.0, lockstep=True, phase="done", laps=2.0, params={"lookahead_m": 0.59},
                          events={"follow": 12.5}, lap_times=[52.0, 92.4], samples=7,
                          compute=ComputeSummary.of([1000, 2000, 3000]), gamma_final=float("nan"))
    record.write(tmp_path / "r.json")
    again = FlightRecord.read(tmp_path / "r.json")
    assert again.path_spec == record.path_spec and isinstance(again.path_spec, PathSpec)
    assert again.compute == ComputeSummary(3, 2.0, 2.0, 3.0, 3.0)
    assert again.gamma_final is None  # NaN is not JSON: it travels as null
    assert again.follow_started == 12.5 and again.ok


def test_a_recorded_nan_parameter_builds_the_follower_again(tmp_path):
    """Backstepping's initial_gamma_dot defaults to NaN ("not set"); the flight record writes it as
    null, and the campaigns rebuild the follower from the record (Table 6's computational effort)."""
    flown = follower_class("backstepping").resolve_params({})
    assert math.isnan(flown["initial_gamma_dot"])
    record = FlightRecord(follower="backstepping", path="helix", path_spec=Helix().for_laps(1).spec(),
                          lap_gamma=2 * math.pi, rate_hz=250.0, lockstep=True, phase="done", params=flown)
    record.write(tmp_path / "r.json")
    again = FlightRecord.read(tmp_path / "r.json")
    assert again.params["initial_gamma_dot"] is None
    follower = make_follower("backstepping", build_path("helix"), again.params, load_airframe())
    assert math.isnan(follower.params["initial_gamma_dot"])
    assert {k: v for k, v in follower.params.items() if k != "initial_gamma_dot"} == \
        {k: v for k, v in flown.items() if k != "initial_gamma_dot"}
    with pytest.raises(FollowerParameterError, match="lookahead_m"):  # null only means "not set" for NaN ones
        make_follower("nlgl", build_path("helix"), {"lookahead_m": None})
