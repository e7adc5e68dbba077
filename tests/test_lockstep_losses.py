"""The lockstep survives a lossy API link: samples and answers lost or delivered twice between the
guidance and the autopilot give the very same flight (autopilot.lockstep, guidance.offboard).

UDP may lose a datagram (a starved reader's socket overflows under a flood: tests/test_robustness.py
saw it on a loaded machine), and before the lockstep sent its samples again a single lost answer left
the autopilot and the guidance waiting for each other until the autopilot dropped its client.  Here
a proxy between them drops and doubles chosen samples and answers, and the flight must fly the truth
log of the same flight on a clean link, byte for byte."""

from __future__ import annotations

import json
import select
import socket
import threading

import pytest

from quadpath_interfaces.mavlink import LOOPBACK, frame_message_id, split_frames
from quadpath_interfaces.mavlink import mavlink as M
from tools import flight
from tools.flight import FlightConfig, fly
from tools.launch import Stack

pytestmark = pytest.mark.integration

FLIGHT = FlightConfig(follower="nlgl", laps=0.05, gcs_streams=False)
# every Nth lockstep datagram of each kind is dropped or delivered twice (odd periods: they never coincide)
DROP_SAMPLE, DOUBLE_SAMPLE, DROP_ANSWER, DOUBLE_ANSWER = 151, 157, 163, 167
ANSWERS = {M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED, M.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET}


def carries(datagram: bytes, ids: set[int]) -> bool:
    frames, _ = split_frames(datagram)
    return any(frame_message_id(f) in ids for f in frames)


class LossyProxy(threading.Thread):
    """Sits on the API link: the guidance sends to ``guidance_side``; what it forwards to the autopilot
    leaves from ``autopilot_side``, which the autopilot takes as its partner and answers (it latches the
    first sender, as PX4 does), and that goes on to the guidance.  Lockstep samples (ODOMETRY) and
    answers (setpoints) are counted, and every Nth of each is dropped or sent twice."""

    def __init__(self, autopilot_port: int):
        super().__init__(daemon=True)
        self.autopilot = (LOOPBACK, autopilot_port)
        self.guidance: tuple[str, int] | None = None
        self.guidance_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.autopilot_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for sock in (self.guidance_side, self.autopilot_side):
            sock.bind((LOOPBACK, 0))
        self.port = self.guidance_side.getsockname()[1]
        self.counts = dict.fromkeys(("samples", "answers"), 0)
        self.dropped = dict.fromkeys(("samples", "answers"), 0)
        self.doubled = dict.fromkeys(("samples", "answers"), 0)
        self.done = threading.Event()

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

    def run(self) -> None:
        socks = [self.guidance_side, self.autopilot_side]
        while not self.done.is_set():
            for sock in select.select(socks, [], [], 0.1)[0]:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self.guidance_side:
                    self.guidance = addr
                    kind = "answers" if carries(data, ANSWERS) else None
                    self._forward(data, self.autopilot_side, self.autopilot, kind, DROP_ANSWER, DOUBLE_ANSWER)
                elif self.guidance is not None:
                    kind = "samples" if carries(data, {M.MAVLINK_MSG_ID_ODOMETRY}) else None
                    self._forward(data, self.guidance_side, self.guidance, kind, DROP_SAMPLE, DOUBLE_SAMPLE)

    def stop(self) -> None:
        self.done.set()
        self.join(5.0)
        for sock in (self.guidance_side, self.autopilot_side):
            sock.close()


@pytest.mark.timeout(400)  # two short flights
def test_lost_and_doubled_samples_and_answers_fly_the_same_flight(tmp_path, monkeypatch):
    clean = fly(FLIGHT, tmp_path / "clean")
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
        lossy = fly(FLIGHT, lossy_dir)
    finally:
        for proxy in proxies:
            proxy.stop()
    assert lossy["completed"], lossy.get("failure")
    (proxy,) = proxies
    assert proxy.counts["samples"] > 3 * DROP_SAMPLE and proxy.counts["answers"] > 3 * DROP_ANSWER, proxy.counts
    assert min(*proxy.dropped.values(), *proxy.doubled.values()) >= 3, (proxy.dropped, proxy.doubled)

    counts = json.loads((lossy_dir / "autopilot.json").read_text())["lockstep"]
    assert counts["misses"] == 0, counts
    # a lost sample or a lost answer: the sample goes again; a doubled sample is answered twice, a
    # doubled answer arrives twice: the copy is dropped with its batch
    assert counts["resends"] >= proxy.dropped["samples"] + proxy.dropped["answers"], (counts, proxy.dropped)
    assert counts["duplicates"] >= proxy.doubled["samples"] + proxy.doubled["answers"], (counts, proxy.doubled)
    answered_again = (lossy_dir / "guidance.log").read_text().count("came again: answered again")
    assert answered_again >= proxy.dropped["answers"] + proxy.doubled["samples"]
    assert (lossy_dir / "truth.bin").read_bytes() == (tmp_path / "clean" / "truth.bin").read_bytes()
