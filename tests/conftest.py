"""Shared fixtures: per-test run folders and a MAVLink ground station on a stack's GCS port."""

from __future__ import annotations

import os
import time

import pytest

os.environ.setdefault("MAVLINK20", "1")


def pytest_configure(config):
    """The ``quadpath_stack`` fixture ships with the package (entry point ``pytest11``, tools.pytest_plugin);
    a checkout whose installed metadata predates it gets it here, so the suite never depends on that."""
    from tools import pytest_plugin

    pm = config.pluginmanager
    if not (pm.has_plugin("quadpath") or pm.is_registered(pytest_plugin)):
        pm.register(pytest_plugin, "quadpath")


def pytest_collection_modifyitems(config, items):
    """The longest tests first (the soak, then the flights over the real processes), the fast unit tests
    last: the two xdist workers then end together, instead of one finishing a long flight alone while
    the other idles.  A stable sort: within each group the order stays the files' own."""
    def weight(item) -> int:
        if item.get_closest_marker("soak"):
            return 0
        return 1 if item.get_closest_marker("integration") else 2

    items.sort(key=weight)


@pytest.fixture
def run_dir(tmp_path, request):
    """A log folder for this test (kept by pytest under its basetemp for post-mortems)."""
    d = tmp_path / request.node.name.replace("/", "_").replace("[", "-").replace("]", "")
    d.mkdir(parents=True, exist_ok=True)
    return d


class GroundStation:
    """A pymavlink connection listening where the autopilot's GCS link sends (like QGroundControl)."""

    def __init__(self, port: int):
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
        self.sim_time_ms = 0
        self.armed = None
        self.landed_state = None
        self.texts: list[str] = []

    def pump(self, wall_timeout: float = 0.2):
        msg = self.conn.recv_match(blocking=True, timeout=wall_timeout)
        while msg is not None:
            self._note(msg)
            msg = self.conn.recv_match(blocking=False)

    def _note(self, msg):
        kind = msg.get_type()
        if hasattr(msg, "time_boot_ms"):
            self.sim_time_ms = max(self.sim_time_ms, msg.time_boot_ms)
        if kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            self.armed = bool(msg.base_mode & 128)
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif kind == "STATUSTEXT":
            self.texts.append(msg.text)

    def wait_until(self, condition, sim_timeout_s: float, wall_timeout_s: float = 120.0) -> bool:
        """Wait in simulated seconds (read from the vehicle's telemetry), never longer than the wall bound."""
        sim_start = None
        wall_end = time.monotonic() + wall_timeout_s
        while time.monotonic() < wall_end:
            self.pump()
            if sim_start is None and self.sim_time_ms:
                sim_start = self.sim_time_ms
            if condition(self):
                return True
            if sim_start is not None and self.sim_time_ms - sim_start > sim_timeout_s * 1000:
                return False
        return False

    def close(self):
        self.conn.close()


@pytest.fixture
def ground_station_factory():
    made = []

    def make(port: int) -> GroundStation:
        gs = GroundStation(port)
        made.append(gs)
        return gs

    yield make
    for gs in made:
        gs.close()
