"""The lockstep survives a lossy API link: samples and answers lost or delivered twice between the
guidance and the autopilot give the very same flight (autopilot.lockstep, guidance.offboard).

UDP may lose a datagram (a starved reader's socket overflows under a flood: tests/test_robustness.py
saw it on a loaded machine), and before the lockstep sent its samples again a single lost answer left
the autopilot and the guidance waiting for each other until the autopilot dropped its client.  Here
a proxy between them drops and doubles chosen samples and answers, and the flight must fly the truth
log of the same flight on a clean link, byte for byte.  On the HIL link, a sensor set the simulator
sends again may arrive after its tick: the autopilot must drop it whole (an EKF would fuse its GPS fix
twice)."""

from __future__ import annotations

import json
import select
import socket
import threading
from dataclasses import replace

import pytest

from quadpath_interfaces.mavlink import CMD_LOCKSTEP_CLIENT, LOOPBACK, frame_message_id, split_frames
from quadpath_interfaces.mavlink import mavlink as M
from tools import flight
from tools.flight import FlightConfig, fly
from tools.launch import Stack

pytestmark = pytest.mark.integration

FLIGHT = FlightConfig(follower="nlgl", laps=0.05, start="hover", gcs_streams=False)
#: long enough for at least three of each kind of loss (DROP_*, DOUBLE_* below)
LOSSY_FLIGHT = replace(FLIGHT, laps=0.15)
# every Nth lockstep datagram of each kind is dropped or delivered twice (odd periods: they never coincide)
DROP_SAMPLE, DOUBLE_SAMPLE, DROP_ANSWER, DOUBLE_ANSWER = 151, 157, 163, 167
ANSWERS = {M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET}


def carries(datagram: bytes, ids: set[int]) -> bool:
    frames, _ = split_frames(datagram)
    return any(frame_message_id(f) in ids for f in frames)


def unregisters(datagram: bytes) -> bool:
    """Whether the datagram carries a client's lockstep unregistration (its last answer)."""
    if not carries(datagram, {M.MAVLINK_MSG_ID_COMMAND_LONG}):
        return False
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    return any(m.get_type() == "COMMAND_LONG" and m.command == CMD_LOCKSTEP_CLIENT and m.param1 < 0.5
               for m in parser.parse_buffer(datagram) or [])


class LinkProxy(threading.Thread):
    """A program between two processes on one link: what ``near`` (the side started behind the proxy)
    sends to ``port`` leaves from the proxy's far socket to ``far`` (which takes the proxy as its
    partner, as PX4 latches the first sender), and what comes back goes on to ``near``.  Subclasses
    choose what to forward (``from_near``, ``from_far``)."""

    def __init__(self, far_port: int):
        super().__init__(daemon=True)
        self.far = (LOOPBACK, far_port)
        self.near: tuple[str, int] | None = None
        self.near_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.far_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for sock in (self.near_side, self.far_side):
            sock.bind((LOOPBACK, 0))
        self.port = self.near_side.getsockname()[1]
        self.done = threading.Event()

    def from_near(self, data: bytes) -> None:
        self.far_side.sendto(data, self.far)

    def from_far(self, data: bytes) -> None:
        self.near_side.sendto(data, self.near)

    def run(self) -> None:
        socks = [self.near_side, self.far_side]
        while not self.done.is_set():
            for sock in select.select(socks, [], [], 0.1)[0]:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self.near_side:
                    self.near = addr
                    self.from_near(data)
                elif self.near is not None:
                    self.from_far(data)

    def stop(self) -> None:
        self.done.set()
        self.join(5.0)
        for sock in (self.near_side, self.far_side):
            sock.close()


class LossyProxy(LinkProxy):
    """On the API link, the guidance behind it: lockstep samples (ODOMETRY) and answers (setpoints)
    are counted, and every Nth of each is dropped or sent twice.  The client's last answer (its
    unregistration) is dropped the first time."""

    def __init__(self, autopilot_port: int):
        super().__init__(autopilot_port)
        self.counts = dict.fromkeys(("samples", "answers"), 0)
        self.dropped = dict.fromkeys(("samples", "answers"), 0)
        self.doubled = dict.fromkeys(("samples", "answers"), 0)
        self.leaves = 0

    def _forward(self, data: bytes, out: socket.socket, to, kind: str | None, drop: int, double: int) -> None:
        copies = 1
        if kind is not None:
            self.counts[kind] += 1
            n = self.counts[kind]
            if n % drop == 0:
                self.dropped[kind] += 1
                return
            if n % double == 0:
                self.doubled[kind] += 1
                copies = 2
        for _ in range(copies):
            out.sendto(data, to)

    def from_near(self, data: bytes) -> None:
        if unregisters(data):
            self.leaves += 1
            if self.leaves == 1:
                return
        kind = "answers" if carries(data, ANSWERS) else None
        self._forward(data, self.far_side, self.far, kind, DROP_ANSWER, DOUBLE_ANSWER)

    def from_far(self, data: bytes) -> None:
        kind = "samples" if carries(data, {M.MAVLINK_MSG_ID_ODOMETRY}) else None
        self._forward(data, self.near_side, self.near, kind, DROP_SAMPLE, DOUBLE_SAMPLE)


@pytest.mark.timeout(400)  # two short flights
def test_lost_and_doubled_samples_and_answers_fly_the_same_flight(tmp_path, monkeypatch):
    clean = fly(LOSSY_FLIGHT, tmp_path / "clean")
    assert clean["completed"], clean.get("failure")

    proxies: list[LossyProxy] = []

    class StackBehindALossyLink(Stack):
        def start(self, name: str, module: str, args: list[str]):
            if module == "guidance":  # it sends to the proxy, which forwards to the autopilot's API port
                at = args.index("--autopilot-port") + 1
                proxy = LossyProxy(int(args[at]))
                proxy.start()
                proxies.append(proxy)
                args = [*args[:at], str(proxy.port), *args[at + 1:]]
            return super().start(name, module, args)

    monkeypatch.setattr(flight, "Stack", StackBehindALossyLink)
    lossy_dir = tmp_path / "lossy"
    try:
        lossy = fly(LOSSY_FLIGHT, lossy_dir)
    finally:
        for proxy in proxies:
            proxy.stop()
    assert lossy["completed"], lossy.get("failure")
    (proxy,) = proxies
    assert proxy.counts["samples"] > 3 * DROP_SAMPLE and proxy.counts["answers"] > 3 * DROP_ANSWER, proxy.counts
    assert min(*proxy.dropped.values(), *proxy.doubled.values()) >= 3, (proxy.dropped, proxy.doubled)

    # the last answer was lost too: its sample came again and the client, still there, answered it again
    assert proxy.leaves == 2, proxy.leaves
    counts = json.loads((lossy_dir / "autopilot.json").read_text())["lockstep"]
    assert counts["misses"] == 0, counts
    # a lost sample or a lost answer: the sample goes again; a doubled sample is answered twice, a
    # doubled answer arrives twice: the copy is dropped with its batch
    assert counts["resends"] >= proxy.dropped["samples"] + proxy.dropped["answers"], (counts, proxy.dropped)
    assert counts["duplicates"] >= proxy.doubled["samples"] + proxy.doubled["answers"], (counts, proxy.doubled)
    answered_again = (lossy_dir / "guidance.log").read_text().count("came again: answered again")
    assert answered_again >= proxy.dropped["answers"] + proxy.doubled["samples"]
    assert (lossy_dir / "truth.bin").read_bytes() == (tmp_path / "clean" / "truth.bin").read_bytes()


class SensorSetEcho(LinkProxy):
    """On the HIL link, the autopilot behind it: every Nth sensor set carrying a HIL_GPS is delivered
    a second time *after* its tick, just before the autopilot's answer goes on to the simulator (which
    sends the next set only then).  That is the copy a simulator sends again when an answer is late,
    arriving once it was answered."""

    def __init__(self, simulator_port: int, every: int):
        super().__init__(simulator_port)
        self.every = every
        self.gps_sets = self.echoed = 0
        self._copy: bytes | None = None

    def from_near(self, data: bytes) -> None:
        if self._copy is not None and carries(data, {M.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS}):
            self.near_side.sendto(self._copy, self.near)  # the copy, after its tick
            self._copy = None
            self.echoed += 1
        super().from_near(data)

    def from_far(self, data: bytes) -> None:
        if carries(data, {M.MAVLINK_MSG_ID_HIL_GPS}):
            self.gps_sets += 1
            if self.gps_sets % self.every == 0:
                self._copy = data
        super().from_far(data)


@pytest.mark.timeout(300)
def test_a_sensor_set_that_comes_again_after_its_tick_is_not_fused_twice(tmp_path, monkeypatch):
    """On the EKF every GPS fix counts: a copy of a set taken again would fuse its fix twice, at the
    next tick, and the flight would depend on when the simulator sent it again (wall time)."""
    ekf = FlightConfig(follower="nlgl", laps=0.05, sensors="px4-sitl", estimator="ekf", gcs_streams=False,
                       max_sim_time_s=12.0)
    fly(ekf, tmp_path / "clean")
    echoes: list[SensorSetEcho] = []

    class StackWithAnEchoingSimulatorLink(Stack):
        def start(self, name: str, module: str, args: list[str]):
            if module == "autopilot":
                at = args.index("--sim-port") + 1
                echo = SensorSetEcho(int(args[at]), every=7)
                echo.start()
                echoes.append(echo)
                args = [*args[:at], str(echo.port), *args[at + 1:]]
            return super().start(name, module, args)

    monkeypatch.setattr(flight, "Stack", StackWithAnEchoingSimulatorLink)
    try:
        fly(ekf, tmp_path / "echoed")
    finally:
        for echo in echoes:
            echo.stop()
    (echo,) = echoes
    assert echo.gps_sets > 50 and echo.echoed >= 8, (echo.gps_sets, echo.echoed)
    summary = json.loads((tmp_path / "echoed" / "autopilot.json").read_text())
    assert summary["duplicate_sensor_sets"] == echo.echoed  # each copy recognised and dropped whole
    assert (tmp_path / "echoed" / "truth.bin").read_bytes() == (tmp_path / "clean" / "truth.bin").read_bytes()
    clean = json.loads((tmp_path / "clean" / "autopilot.json").read_text())
    assert clean["duplicate_sensor_sets"] == 0
