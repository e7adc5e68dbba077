"""Issue 10 §5, robustness under hostile traffic at both MAVLink links (GCS and API):

* a seeded, bounded fuzz of every hostile kind (tests.hostile_frames) while the vehicle hovers in
  OFFBOARD on a valid setpoint stream: it stays armed, in OFFBOARD, at its hover point, answers a
  command, and no process logs a traceback;
* a lockstep flight flooded with 10k inert datagrams a second (junk, and well-formed frames for
  someone else): no lockstep answer missed, and the very same truth log, byte for byte, as the same
  flight without the flood (flown as fast as it goes, the flooded one at most 4× real time: the
  ceiling must not change the flight either).  The autopilot spends some 10 µs on a datagram of junk and 15 on a frame
  for someone else (pymavlink decodes it whole) on an idle core, several times that on a busy one,
  so there it may not read them all: the kernel drops the rest, and the lockstep must hold all the same.

``QUADPATH_FUZZ_SEED=N`` replays the fuzz with another seed; a failure names the seed it ran."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import random
import socket
import threading
import time
from pathlib import Path

import pytest

from quadpath_interfaces.mavlink import LOOPBACK
from quadpath_interfaces.mavlink import mavlink as M
from quadpath_interfaces.px4 import FlightMode
from tests.hostile_frames import POSITION_MASK, HostileFrames, encoder
from tests.mavlink_gcs import Gcs, realtime_stack, wall_bound
from tools.flight import FlightConfig, fly
from tools.launch import StackPorts

pytestmark = pytest.mark.integration

FUZZ_SEED = int(os.environ.get("QUADPATH_FUZZ_SEED", "20261216"))
FUZZ_FRAMES = 24_000  # both links together (the issue asks for at least 20k)
FUZZ_DATAGRAMS_PER_SIM_S = 600  # ~2.4 a HIL tick: 3000 a wall second at 5× real time
SETPOINT_PERIOD_S = 0.02  # wall, the companion's hover stream: 10 Hz of simulated time at 5×
OFFBOARD_LOSS_S = 5.0  # COM_OF_LOSS_T: 1 wall s at 5×, as a busy machine may starve the test's stream (default 1 s)
DISCARD_PER_WAKE = 256  # datagrams the stream throws away each wake-up
GCS_READS_PER_WAKE = 500  # messages the ground station parses between two slices of the fuzz
HOVER_TOLERANCE_M = 0.3
HANG_GUARD_SPEED = 1.0  # the wall bounds of the simulated-time waits: a busy machine runs the 5× stack at 1×
SETTLED_M = 0.15  # the hold reached before the fuzz starts (the take-off overshoots by ~0.55 m)
ARRIVED = 0.9  # share of the frames sent that the autopilot must have read (rx + dropped): no kernel drops to speak of

FLOOD_DATAGRAMS_PER_S = 10_000  # both links together, wall
FLOOD_POOL = 4_000  # distinct inert datagrams, sent round and round
FLOOD_REACHED = 20_000  # pieces of junk the autopilot must have read and dropped on each link
# from the ground, as a real flight: the flood also meets the take-off's commands.  It must last more
# than 5 wall seconds, and a fast machine flies these 32 simulated s in 1.5: the flooded flight keeps to
# at most 4× real time (sitl --max-speed), which a slow machine does not reach anyway
FLOOD_FLIGHT = FlightConfig(follower="nlgl", laps=0.1, gcs_streams=False)
FLOOD_MAX_SPEED = 4.0
REGISTERED = "lockstep client"  # the autopilot's log line once the guidance registered (and latched the API link)


def summary(run_dir: Path, name: str) -> dict:
    return json.loads((run_dir / f"{name}.json").read_text())


def read_by_link(ap_summary: dict) -> dict[str, int]:
    """Per link, everything the autopilot read: decoded messages and dropped pieces."""
    return {name: link["rx"] + link["dropped"] for name, link in ap_summary["links"].items()}


def no_tracebacks(run_dir: Path) -> list[str]:
    return [log.name for log in sorted(run_dir.glob("*.log")) if "Traceback" in log.read_text(errors="replace")]


class HoverStream(threading.Thread):
    """A companion on the API link holding the vehicle at ``hover`` with position setpoints, as an
    offboard client must (PX4: at least 2 Hz).  A bare socket where the API link sends: what comes
    back (ACKs of the fuzz's commands, STATUSTEXTs, telemetry) is read and thrown away unparsed, so
    nothing can hold the stream up."""

    def __init__(self, ports: StackPorts, hover: tuple[float, float, float]):
        super().__init__(name="hover-stream", daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((LOOPBACK, ports.api_remote))
        self.sock.setblocking(False)
        self.autopilot = (LOOPBACK, ports.api_bind)
        x, y, z = hover
        self.setpoint = M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, POSITION_MASK,
                                                                        x, y, z, 0, 0, 0, 0, 0, 0, 0, 0)
        self.mav = encoder(1, M.MAV_COMP_ID_ONBOARD_COMPUTER)
        self.done = threading.Event()

    def run(self) -> None:
        while not self.done.is_set():
            self.sock.sendto(bytes(self.setpoint.pack(self.mav)), self.autopilot)
            with contextlib.suppress(OSError):
                for _ in range(DISCARD_PER_WAKE):
                    self.sock.recv(65535)
            self.done.wait(SETPOINT_PERIOD_S)

    def stop(self) -> None:
        self.done.set()
        self.join(5.0)
        self.sock.close()


def paced_send(sock: socket.socket, datagrams: list[tuple[tuple[str, int], bytes]], gcs: Gcs,
               per_sim_s: float) -> None:
    """Send (address, datagram) pairs at ``per_sim_s`` a *simulated* second, read off the vehicle's
    telemetry: a starved autopilot slows simulated time, and the fuzz with it, so every frame is read
    (none lost in the kernel) on a busy machine too."""
    start_ms, i = gcs.sim_ms, 0
    wall_end = time.monotonic() + wall_bound(len(datagrams) / per_sim_s, speed=HANG_GUARD_SPEED)
    while i < len(datagrams):
        gcs.drain(GCS_READS_PER_WAKE)
        due = min(len(datagrams), int((gcs.sim_ms - start_ms) * 1e-3 * per_sim_s) + 1)
        for address, datagram in datagrams[i:due]:
            sock.sendto(datagram, address)
        i = max(i, due)
        assert time.monotonic() < wall_end, f"simulated time stood still in the fuzz: {i} of {len(datagrams)} sent"
        time.sleep(0.005)


def test_seeded_fuzz_at_both_links_while_hovering_in_offboard(run_dir):
    seed = f"fuzz seed {FUZZ_SEED} (QUADPATH_FUZZ_SEED={FUZZ_SEED} replays it)"
    print(seed)  # pytest shows it with any failure, an unexpected exception included
    rng = random.Random(FUZZ_SEED)
    ap_summary = run_dir / "autopilot.json"
    sent = {"gcs": 0, "api": 0}
    with realtime_stack(run_dir, "--summary", str(ap_summary), "--param", f"COM_OF_LOSS_T={OFFBOARD_LOSS_S}") \
            as (stack, gcs):
        gcs.take_off()
        north, east, _ = gcs.position
        hover = (north, east, -2.5)  # MIS_TAKEOFF_ALT, where the take-off settles
        stream = HoverStream(stack.ports, hover)
        stream.start()
        fuzzer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            gcs.pump(0.5)  # a few setpoints first: OFFBOARD needs a live stream
            assert gcs.set_mode(FlightMode.OFFBOARD) == M.MAV_RESULT_ACCEPTED, gcs.texts[-3:]
            assert gcs.wait_sim(lambda g: math.dist(g.position, hover) < SETTLED_M, 40.0, HANG_GUARD_SPEED), \
                f"never settled at {hover}: {gcs.position}"
            attitude = gcs.last.get("ATTITUDE")
            frames = HostileFrames(rng, (*hover, attitude.yaw if attitude else 0.0))
            fuzzer.bind((LOOPBACK, 0))
            links = {"gcs": (LOOPBACK, stack.ports.gcs_bind), "api": (LOOPBACK, stack.ports.api_bind)}
            plan = []
            for datagram in frames.datagrams(FUZZ_FRAMES, "hostile"):
                name = rng.choice(("gcs", "api"))
                plan.append((links[name], datagram))
                sent[name] += 1
            paced_send(fuzzer, plan, gcs, FUZZ_DATAGRAMS_PER_SIM_S)

            gcs.sleep_sim(2.0, HANG_GUARD_SPEED)
            assert gcs.armed, f"disarmed by the fuzz; {seed}; texts {gcs.texts[-5:]}"
            assert gcs.custom_mode == FlightMode.OFFBOARD, f"left OFFBOARD ({gcs.custom_mode:#x}); {seed}"
            off = math.dist(gcs.position, hover)
            assert off < HOVER_TOLERANCE_M, f"{off:.2f} m from the hover point {hover}; {seed}"
            ack = gcs.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE, wall_s=10.0)
            assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED, f"no answer after the fuzz; {seed}"
            assert stack.processes["autopilot"].running() and stack.processes["sitl"].running(), seed
        finally:
            fuzzer.close()
            stream.stop()
    assert no_tracebacks(run_dir) == [], seed
    read = read_by_link(summary(run_dir, "autopilot"))
    for name, n in sent.items():  # the frames arrived and were read: the fuzz was not lost in the kernel
        assert read[name] >= ARRIVED * n, f"{name}: read {read[name]} of {n} datagrams sent; {seed}"
    assert sum(frames.counts.values()) >= FUZZ_FRAMES and set(frames.counts) == frames.kinds, frames.counts


class Flooder(threading.Thread):
    """10k inert datagrams a wall second at both of the autopilot's links, from the moment the
    guidance has registered (before that the flood's socket would be latched as the API partner)
    until stopped.  A token bucket: a late wake-up sends the backlog, so the rate holds on average."""

    def __init__(self, ports: StackPorts, run_dir: Path, per_s: float, seed: int):
        super().__init__(name="flooder", daemon=True)
        frames = HostileFrames(random.Random(seed))
        self.pool = [d for d in frames.datagrams(FLOOD_POOL, "inert") if d]
        self.targets = ((LOOPBACK, ports.gcs_bind), (LOOPBACK, ports.api_bind))
        self.log = run_dir / "autopilot.log"
        self.per_s = per_s
        self.done = threading.Event()
        self.sent = [0, 0]
        self.duration_s = 0.0

    def _registered(self) -> bool:
        return self.log.exists() and REGISTERED in self.log.read_text(errors="replace")

    def run(self) -> None:
        while not self._registered():
            if self.done.wait(0.05):
                return
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            start, n, pool = time.monotonic(), 0, self.pool
            while not self.done.is_set():
                due = int((time.monotonic() - start) * self.per_s)
                while n < due:
                    link = n & 1
                    sock.sendto(pool[n % len(pool)], self.targets[link])
                    self.sent[link] += 1
                    n += 1
                time.sleep(0.002)
            self.duration_s = time.monotonic() - start
        finally:
            sock.close()

    def stop(self) -> None:
        self.done.set()
        self.join(10.0)


@pytest.mark.timeout(400)  # two short flights
def test_a_lockstep_flight_under_a_flood_flies_bit_identically(tmp_path):
    quiet = tmp_path / "quiet"
    m = fly(FLOOD_FLIGHT, quiet, ports=StackPorts.allocate())
    assert m["completed"], m.get("failure")

    flooded, ports = tmp_path / "flooded", StackPorts.allocate()
    flooder = Flooder(ports, flooded, FLOOD_DATAGRAMS_PER_S, seed=7)
    flooder.start()
    try:
        m = fly(dataclasses.replace(FLOOD_FLIGHT, max_speed=FLOOD_MAX_SPEED), flooded, ports=ports)
    finally:
        flooder.stop()
    assert m["completed"], m.get("failure")
    sent = sum(flooder.sent)
    assert flooder.duration_s > 5.0 and sent >= 0.95 * FLOOD_DATAGRAMS_PER_S * flooder.duration_s, \
        f"the flood fell short: {sent} datagrams in {flooder.duration_s:.1f} s"
    ap = summary(flooded, "autopilot")
    for name, link in ap["links"].items():  # it reached both links (the kernel drops what is not read in time)
        assert link["dropped"] >= FLOOD_REACHED, f"{name}: {link} of {flooder.sent} datagrams sent"
    assert ap["lockstep"]["misses"] == 0 and ap["lockstep"]["answered"] > 0, ap["lockstep"]
    # the chain never stalled a second, unless the kernel dropped (or the flood delayed) a lockstep datagram
    # that the autopilot then asked for again (autopilot.lockstep): that is a recovery, not a stall
    assert summary(flooded, "sitl")["sensor_resends_running"] == 0 or ap["lockstep"]["resends"] > 0
    assert (flooded / "truth.bin").read_bytes() == (quiet / "truth.bin").read_bytes()
    assert no_tracebacks(flooded) == []
