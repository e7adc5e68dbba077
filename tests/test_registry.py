"""The registry's names (guidance.registry.entries): every installed distribution's entry points, read
once per process (a scan costs tens of ms and a flight asks seven times), read again on ``rescan``; a
name registered twice keeps its first target, with a warning."""

from __future__ import annotations

import logging
from types import SimpleNamespace

import pytest

from guidance import registry


@pytest.fixture
def fake_entry_points(monkeypatch):
    scans = []
    installed = {"g": [SimpleNamespace(name="b", value="pkg.b:B", dist=SimpleNamespace(name="one")),
                       SimpleNamespace(name="a", value="pkg.a:A", dist=SimpleNamespace(name="one"))]}

    def entry_points(group):
        scans.append(group)
        return list(installed.get(group, []))

    monkeypatch.setattr(registry, "entry_points", entry_points)
    registry.rescan()
    yield installed, scans
    registry.rescan()  # the real distributions again for the tests after this one


def test_names_are_read_once_per_process_until_a_rescan(fake_entry_points):
    installed, scans = fake_entry_points
    first = registry.entries("g")
    assert list(first) == ["a", "b"] and first["a"].target == "pkg.a:A" and first["a"].distribution == "one"
    first["c"] = None  # the caller's own dict: the registry's copy is not changed
    assert list(registry.entries("g")) == ["a", "b"] and scans == ["g"]
    installed["g"].append(SimpleNamespace(name="c", value="pkg.c:C", dist=None))  # a plugin installed meanwhile
    assert "c" not in registry.entries("g")
    registry.rescan()
    assert list(registry.entries("g")) == ["a", "b", "c"] and scans == ["g", "g"]


def test_a_name_registered_twice_keeps_its_first_target(fake_entry_points, caplog):
    installed, _ = fake_entry_points
    installed["g"].append(SimpleNamespace(name="a", value="other.a:A", dist=SimpleNamespace(name="two")))
    with caplog.at_level(logging.WARNING, logger="guidance.registry"):
        assert registry.entries("g")["a"].target == "pkg.a:A"
    assert "registered twice (one, two)" in caplog.text
