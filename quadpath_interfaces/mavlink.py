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

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402  (needs MAVLINK20 first)

log = logging.getLogger(__name__)

LOOPBACK = "127.0.0.1"
MAX_DATAGRAMS_PER_READ = 64  # per receive call; a flood must not keep a program's loop from running

#: quadpath's lockstep-client registration (DESIGN §5), in the MAV_CMD_USER range:
#: param1 = 1 register / 0 unregister, param2 = message id the client answers (e.g. ODOMETRY 331),
#: param3 = that message's interval in µs.  While registered, each such sample must be answered by
#: a setpoint carrying the sample's timestamp before the autopilot passes the tick it is due at.
CMD_LOCKSTEP_CLIENT = mavlink.MAV_CMD_USER_1

#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arming or disarming (PX4 and ArduPilot)
FORCE_ARM_MAGIC = 21196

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


class UdpEndpoint:
    """A UDP socket that speaks MAVLink 2 to one partner.

    ``bind``: local (host, port); ``remote``: where to send before anyone has written to us.
    With ``latch`` the first sender becomes the partner, as PX4 does for localhost."""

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
        self.mav.robust_parsing = True
        self.rx_messages = 0
        self.rx_dropped = 0
        self.tx_messages = 0
        self.tx_errors = 0

    # pymavlink calls file.write(buf) from MAVLink.send()
    def write(self, data: bytes) -> None:
        if self.remote is None:
            return
        try:
            self.sock.sendto(data, self.remote)
            self.tx_messages += 1
        except OSError:
            self.tx_errors += 1

    def send(self, msg) -> None:
        self.mav.send(msg)

    def send_all(self, msgs, max_datagram: int = 1400) -> None:
        """Send several messages packed into as few datagrams as fit (PX4 does the same)."""
        mav = self.mav
        chunk = bytearray()
        for msg in msgs:
            buf = msg.pack(mav)
            mav.seq = (mav.seq + 1) % 256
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

    def receive_with_sender(self) -> list:
        """Like ``receive``, as (message, sender address) pairs.  At most MAX_DATAGRAMS_PER_READ
        datagrams per call: under a flood the caller's loop still runs between reads (DESIGN §9);
        what is left stays readable for the next select."""
        out = []
        for _ in range(MAX_DATAGRAMS_PER_READ):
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
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # pymavlink raises on some malformed frames even when robust
                self.rx_dropped += 1
                msgs = []
            if self.mav.buf_len() > 0:  # a frame cut off at the datagram's end
                self.rx_dropped += 1
            self._reset_parser()
            for m in msgs:
                if m.get_type() == "BAD_DATA" or m.get_msgId() < 0:
                    self.rx_dropped += 1
                else:
                    self.rx_messages += 1
                    out.append((m, addr))
        return out

    def _reset_parser(self) -> None:
        """Each datagram holds whole frames (MAVLink over UDP): what one leaves unfinished is garbage,
        and must not swallow the start of the next datagram."""
        mav = self.mav
        mav.buf, mav.buf_index = bytearray(), 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def close(self) -> None:
        self.sock.close()


class SocketWaiter:
    """Waits for readable sockets, first polling without sleeping for up to ``spin_s``.

    In lockstep the partner answers within tens of µs, and a process woken from sleep costs more
    than that (a loopback round trip falls from ~120 to ~40 µs here).  Spinning only pays while a
    core is free for the partner, so the waiter keeps a running hit rate and stops spinning for a
    while when most spins end empty (a loaded machine, or several stacks sharing the cores)."""

    BACK_OFF_WAITS = 2000

    def __init__(self, spin_s: float = 0.0):
        self.spin_s = spin_s
        self._hit_rate = 1.0
        self._skip = 0

    def wait(self, socks: list, timeout_s: float) -> list:
        if self.spin_s > 0.0 and self._skip == 0 and timeout_s > 0.0:
            end = time.perf_counter() + min(self.spin_s, timeout_s)
            while True:
                ready = select.select(socks, [], [], 0.0)[0]
                if ready:
                    self._hit_rate = 0.95 * self._hit_rate + 0.05
                    return ready
                if time.perf_counter() >= end:
                    break
                os.sched_yield()
            self._hit_rate *= 0.95
            if self._hit_rate < 0.3:
                self._skip, self._hit_rate = self.BACK_OFF_WAITS, 1.0
            timeout_s -= self.spin_s
        elif self._skip:
            self._skip -= 1
        return select.select(socks, [], [], max(timeout_s, 0.0))[0]
