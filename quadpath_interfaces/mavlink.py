"""MAVLink set-up shared by the three programs: the dialect, UDP endpoints, quadpath's own commands.

Every program speaks MAVLink 2 (common dialect) over UDP on 127.0.0.1.  ``UdpEndpoint`` is one
socket with PX4 SITL's addressing rule (reference/mavlink-px4-compat-facts.md §2): it sends to a
configured remote until the first datagram arrives, then latches that sender as its partner.
Malformed input never raises: bad frames are counted and dropped (DESIGN §9).
"""

from __future__ import annotations

import logging
import os
import select
import socket
import time

from pymavlink.dialects.v20 import common as mavlink

from quadpath_interfaces.codec import SIGNATURE_BLOCK_LEN, Record, decode_frame, decode_signed_frame
from quadpath_interfaces.signing import LinkSigning, Rejection, RejectionHook, frame_message_id

os.environ.setdefault("MAVLINK20", "1")  # pymavlink.mavutil, where a program uses it, speaks MAVLink 2 too
log = logging.getLogger(__name__)

LOOPBACK = "127.0.0.1"
MAX_DATAGRAM = 1400  # bytes of MAVLink frames per datagram we send (below a typical MTU)
MAX_DATAGRAMS_PER_READ = 64  # per receive call; a flood must not keep a program's loop from running

#: quadpath's lockstep-client registration (DESIGN §5), in the MAV_CMD_USER range:
#: param1 = 1 register / 0 unregister, param2 = message id the client answers (e.g. ODOMETRY 331),
#: param3 = that message's interval in µs.  While registered, each such sample must be answered by
#: a setpoint carrying the sample's timestamp before the autopilot passes the tick it is due at.
#: An unregistration with param4 = 1 says the client's flight is over and the run may end with it
#: (an autopilot started with --end-with-client then sets HIL_FLAG_RUN_OVER).
CMD_LOCKSTEP_CLIENT = mavlink.MAV_CMD_USER_1

#: COMPONENT_ARM_DISARM param2 that forces arming or disarming (PX4 and ArduPilot: skip the checks).
FORCE_ARM_MAGIC = 21196

#: HIL_ACTUATOR_CONTROLS.flags: PX4's LOCKSTEP bit, and quadpath's own RUN_OVER (a bit far above
#: MAVLink's): an autopilot started with --end-with-client sets it from the tick its lockstep client
#: left saying its flight is over (CMD_LOCKSTEP_CLIENT 0 with param4 1: ``quadpath fly --finish
#: hover``); the simulator takes that step and ends the run once every vehicle's autopilot has asked,
#: so the run ends at a determined instant.  A client that leaves after a fault does not ask: the
#: autopilot's failsafe still lands the vehicle.
HIL_FLAG_LOCKSTEP = 1
HIL_FLAG_RUN_OVER = 1 << 32

STATUSTEXT_CHUNK = 50  # characters of STATUSTEXT.text; longer texts travel in chunks (MAVLink 2 id, chunk_seq)


def statustext_messages(severity: int, text: str, text_id: int) -> list:
    """STATUSTEXT messages for ``text``: one if it fits, else chunks sharing a non-zero ``text_id``."""
    data = text.encode("utf-8", errors="replace")
    if len(data) <= STATUSTEXT_CHUNK:
        return [mavlink.MAVLink_statustext_message(severity, data, 0, 0)]
    chunks = [data[i:i + STATUSTEXT_CHUNK] for i in range(0, len(data), STATUSTEXT_CHUNK)][:256]
    text_id = (text_id - 1) % 65535 + 1  # never 0: 0 means "not chunked"
    return [mavlink.MAVLink_statustext_message(severity, c, text_id, i) for i, c in enumerate(chunks)]


#: Component ids used by quadpath's programs.
COMP_AUTOPILOT = mavlink.MAV_COMP_ID_AUTOPILOT1  # 1, what MAVSDK calls "has_autopilot"
COMP_SIMULATOR = 200  # as PX4's Gazebo plugin
COMP_ONBOARD = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER  # 191, the guidance (companion computer)


MAGIC_V2, MAGIC_V1 = mavlink.PROTOCOL_MARKER_V2, mavlink.PROTOCOL_MARKER_V1
V2_HEADER_LEN, V1_HEADER_LEN, CRC_LEN = mavlink.HEADER_LEN_V2, mavlink.HEADER_LEN_V1, 2
INCOMPAT_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED


def frame_length(data, i: int) -> int | None:
    """Length of the frame starting at ``data[i]`` as its header claims; None if no magic byte (or
    not even the header's first three bytes) is there."""
    if i + 3 > len(data):
        return None
    magic, payload_len = data[i], data[i + 1]
    if magic == MAGIC_V2:
        return V2_HEADER_LEN + payload_len + CRC_LEN + (SIGNATURE_BLOCK_LEN if data[i + 2] & INCOMPAT_SIGNED else 0)
    if magic == MAGIC_V1:
        return V1_HEADER_LEN + payload_len + CRC_LEN
    return None


def split_frames(data: bytes) -> tuple[list[bytes], int]:
    """(candidate frames, pieces of garbage) of one received datagram, cut as pymavlink's robust
    parser cuts a stream: the bytes before a magic byte are one piece of garbage, a frame is as long
    as its header claims (a bad one is dropped whole), a frame cut off by the datagram's end is
    garbage, and so is a MAVLink 2 frame with incompatibility flags other than "signed"."""
    frames, garbage, i, end = [], 0, 0, len(data)
    while i < end:
        if data[i] != MAGIC_V2 and data[i] != MAGIC_V1:
            garbage += 1
            i = _next_magic(data, i)
            continue
        n = frame_length(data, i)
        if n is None or i + n > end:
            return frames, garbage + 1
        if data[i] == MAGIC_V2 and data[i + 2] & ~INCOMPAT_SIGNED:
            garbage += 1
        else:
            frames.append(data[i:i + n])
        i += n
    return frames, garbage


def _next_magic(data: bytes, start: int) -> int:
    found = [j for j in (data.find(MAGIC_V2, start), data.find(MAGIC_V1, start)) if j >= 0]
    return min(found) if found else len(data)


class UdpEndpoint:
    """A UDP socket that speaks MAVLink 2 to one partner.

    ``bind``: local (host, port); ``remote``: where to send before anyone has written to us.
    With ``latch`` the first sender becomes the partner, as PX4 does for localhost.
    ``use_signing`` makes it sign what it sends and refuse what is not signed with the same key
    (quadpath_interfaces.signing); refused frames are counted in ``rx_rejected``, apart from the
    malformed ones in ``rx_dropped``."""

    def __init__(self, bind: tuple[str, int] | None, remote: tuple[str, int] | None,
                 system_id: int, component_id: int, latch: bool = True, name: str = "link"):
        self.name = name
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self.sock.bind(bind if bind is not None else (LOOPBACK, 0))
        self.sock.setblocking(False)
        self.remote = remote
        self.latch = latch
        self.partner_latched = False
        self.mav = mavlink.MAVLink(self, srcSystem=system_id, srcComponent=component_id)
        self.rx_messages = 0
        self.rx_dropped = 0
        self.tx_messages = 0
        self.tx_errors = 0
        self.signing: LinkSigning | None = None
        self.on_rejected: RejectionHook | None = None  # told of every refused frame
        self.rx_rejected = {why.value: 0 for why in Rejection}
        self._decoder = self.mav

    def use_signing(self, signing: LinkSigning | None) -> None:
        """Sign and check with ``signing`` from now on (None: neither).  pymavlink signs what is
        sent; what arrives is checked by ``signing`` and decoded by a MAVLink without a key."""
        self.signing = signing
        state = self.mav.signing
        if signing is None:
            state.secret_key, state.sign_outgoing, self._decoder = None, False, self.mav
            return
        state.secret_key, state.sign_outgoing, state.link_id = signing.secret, True, signing.link_id
        self._decoder = mavlink.MAVLink(None)

    # pymavlink calls file.write(buf) from MAVLink.send()
    def write(self, data: bytes) -> None:
        if self.remote is None:
            return
        try:
            self.sock.sendto(data, self.remote)
            self.tx_messages += 1
        except OSError:
            self.tx_errors += 1

    def frame(self, msg) -> bytes:
        """One message as a frame with this link's next sequence number: a codec record packs (and
        signs) itself, the fast path; anything else goes through pymavlink."""
        mav = self.mav
        signing = self.signing
        if isinstance(msg, Record):
            if signing is None:
                buf = msg.pack(mav.seq, mav.srcSystem, mav.srcComponent)
            else:
                buf = msg.pack_signed(mav.seq, mav.srcSystem, mav.srcComponent, signing.link_id,
                                      signing.clock.stamp(), signing.secret)
            mav.seq = (mav.seq + 1) % 256
            return buf
        if signing is not None:
            mav.signing.timestamp = signing.clock.stamp()  # pymavlink signs with it
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        return buf

    def send(self, msg) -> None:
        self.write(self.frame(msg))

    def send_all(self, msgs, max_datagram: int = MAX_DATAGRAM) -> None:
        """Send several messages packed into as few datagrams as fit (PX4 does the same)."""
        self.send_frames([self.frame(m) for m in msgs], max_datagram)

    def send_frames(self, frames, max_datagram: int = MAX_DATAGRAM) -> None:
        """Frames (from ``frame``) in as few datagrams as fit."""
        if len(frames) == 1:
            self.write(frames[0])
            return
        chunk = bytearray()
        for buf in frames:
            if chunk and len(chunk) + len(buf) > max_datagram:
                self.write(bytes(chunk))
                chunk = bytearray()
            chunk += buf
        if chunk:
            self.write(bytes(chunk))

    def fileno(self) -> int:
        return self.sock.fileno()

    @property
    def local_port(self) -> int:
        return self.sock.getsockname()[1]

    def receive(self) -> list:
        """Every message waiting on the socket, in arrival order (never blocks, never raises)."""
        return [msg for msg, _ in self.receive_with_sender()]

    def receive_with_sender(self, max_datagrams: int = MAX_DATAGRAMS_PER_READ) -> list:
        """Like ``receive``, as (message, sender address) pairs.  At most ``max_datagrams`` datagrams
        per call: under a flood the caller's loop still runs between reads (DESIGN §9); what is left
        stays readable for the next select (or is dropped by the kernel when the socket overflows)."""
        out = []
        for _ in range(max_datagrams):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:  # e.g. ICMP errors surfacing on the socket
                return out
            if self.latch and not self.partner_latched:
                self.remote = addr
                self.partner_latched = True
                log.info("%s: partner %s:%d", self.name, *addr)
            for msg in self._decode_datagram(data):
                out.append((msg, addr))
        return out

    def _decode_datagram(self, data: bytes) -> list:
        """The valid messages of one datagram; everything else is counted in ``rx_dropped``.

        Each datagram holds whole frames (MAVLink over UDP), so it is cut into frames by their
        headers and only those are decoded: garbage is skipped at C speed (pymavlink's robust parser
        walks it byte by byte in Python, which let a flood of junk stall the loop), and what one
        datagram leaves unfinished never swallows the start of the next.  On a signing link a whole
        frame is then checked: what is refused is counted apart from what is malformed."""
        out = []
        decode = self._decoder.decode
        signing = self.signing
        frames, garbage = split_frames(data)
        self.rx_dropped += garbage
        for frame in frames:
            try:
                msg = decode_frame(frame)  # streaming messages, unsigned: no pymavlink objects
                if msg is None and signing is not None:
                    msg = decode_signed_frame(frame)  # the same for signed ones (checked below)
                if msg is None:
                    msg = decode(bytearray(frame))
            except Exception:  # noqa: BLE001 - a bad CRC or length (MAVError), or pymavlink failing on odd input
                self.rx_dropped += 1
                continue
            if msg.get_msgId() < 0:  # an id the dialect does not know
                self.rx_dropped += 1
            elif signing is not None and (why := signing.check(frame)) is not None:
                self._rejected(why, frame)
            else:
                self.rx_messages += 1
                out.append(msg)
        return out

    def _rejected(self, why: Rejection, frame: bytes) -> None:
        self.rx_rejected[why.value] += 1
        if self.on_rejected is not None:
            self.on_rejected(why, frame_message_id(frame))

    def close(self) -> None:
        self.sock.close()


#: how long a lockstep wait polls before it sleeps (µs).  The partner's turn takes 0.3–1 ms here (the
#: guidance's samples included); a wait that spins through it costs the sender no wake-up of a
#: sleeping process: a quiet machine flew NLGL 1.3–1.4× faster than with 200 µs (README Performance)
SPIN_US = 2000.0


class SocketWaiter:
    """Waits for readable sockets, first polling without sleeping for up to ``spin_s``.

    In lockstep the partner answers within tens of µs, and a process woken from sleep costs more
    than that (a loopback round trip falls from ~120 to ~40 µs here).  Spinning only pays while a
    core is free for the partner, so the waiter keeps a running hit rate and stops spinning for a
    while when most spins end empty (a loaded machine, or several stacks sharing the cores).  It
    counts its spins, the spins that found data and the sleeps (``summary``), for ``quadpath bench``.
    (Sleeping first through the part of the wait the partner always needs was measured too, README
    *Performance*: it did not pay.)"""

    BACK_OFF_WAITS = 2000

    def __init__(self, spin_s: float = 0.0):
        self.spin_s = spin_s
        self._hit_rate = 1.0
        self._skip = 0
        self.spins = self.hits = self.sleeps = 0

    def wait(self, socks: list, timeout_s: float) -> list:
        if self.spin_s <= 0.0 or timeout_s <= 0.0:
            return select.select(socks, [], [], max(timeout_s, 0.0))[0]
        if self._skip == 0:
            self.spins += 1
            end = time.perf_counter() + min(self.spin_s, timeout_s)
            while True:
                ready = select.select(socks, [], [], 0.0)[0]
                if ready:
                    self.hits += 1
                    self._hit_rate = 0.95 * self._hit_rate + 0.05
                    return ready
                if time.perf_counter() >= end:
                    break
                os.sched_yield()
            self._hit_rate *= 0.95
            if self._hit_rate < 0.3:
                self._skip, self._hit_rate = self.BACK_OFF_WAITS, 1.0
            timeout_s -= self.spin_s
        else:
            self._skip -= 1
        self.sleeps += 1
        return select.select(socks, [], [], max(timeout_s, 0.0))[0]

    def summary(self) -> dict:
        """How the waits went: spins, spins that found data, sleeps until woken (or timed out)."""
        return {"spins": self.spins, "spin_hits": self.hits, "sleeps": self.sleeps}
