"""The lockstep offboard client (DESIGN §5.2–5.3).

A client registers with CMD_LOCKSTEP_CLIENT, naming the telemetry message it answers (ODOMETRY) and
its interval.  From then on each such sample, stamped with the autopilot's clock, must be answered by
a setpoint carrying the same stamp.  Everything the client sends up to and including that answer is
one *batch*, applied at the first control tick at or after stamp + QP_LINK_LAT_MS.  Before computing a
tick, the autopilot waits until every batch due by then has arrived.  So the same configuration flies
the same way at any machine speed: the client's commands take effect at determined simulated times.

UDP may lose a datagram (a socket's buffer overflows when its reader is starved of the CPU under a
flood), and in lockstep a lost sample or a lost answer would leave both sides waiting for each other.
So an unanswered sample is sent again every ``SAMPLE_RESEND_S`` of wall time; the client answers a
sample it has already answered with that answer again (guidance.offboard), and an answer for a sample
already answered is dropped here with everything sent with it: the flight is the same whichever
copies arrive.  A client that does not answer within ``timeout_s`` of wall time is dropped (a counted
miss, a STATUSTEXT), and the autopilot carries on: the offboard-loss failsafe then runs in simulated time.
"""

from __future__ import annotations

import logging
from collections import deque
from dataclasses import dataclass, field

log = logging.getLogger(__name__)

SAMPLE_RESEND_S = 0.25  # wall s without an answer before the sample goes again (a datagram may be lost)

#: a client's counters, as the autopilot's summary reports them
LOCKSTEP_COUNTS = ("answered", "misses", "resends", "duplicates")

ANSWER_TYPES = ("SET_POSITION_TARGET_LOCAL_NED", "SET_ACTUATOR_CONTROL_TARGET")

#: why a client is gone when it unregistered itself (CMD_LOCKSTEP_CLIENT 0), and when it said, leaving,
#: that its flight is over and the run may end (param4 1)
CLIENT_LEFT = "client left"
CLIENT_FINISHED = "client finished its flight"


def answer_stamp_us(msg) -> int | None:
    """The sample time an answer refers to, in µs (SET_POSITION_TARGET carries ms)."""
    kind = msg.get_type()
    if kind == "SET_POSITION_TARGET_LOCAL_NED":
        return int(msg.time_boot_ms) * 1000
    if kind == "SET_ACTUATOR_CONTROL_TARGET":
        return int(msg.time_usec)
    return None


@dataclass
class LockstepClient:
    address: tuple[str, int]
    message_id: int
    interval_us: int
    latency_us: int = 0
    outstanding: deque = field(default_factory=deque)  # sample stamps (µs) sent, not yet answered
    samples: dict = field(default_factory=dict)  # stamp (µs) -> the sample message, while outstanding
    batches: deque = field(default_factory=deque)  # (due µs, [messages])
    pending: list = field(default_factory=list)  # messages since the last answer
    answered: int = 0
    misses: int = 0
    last_answered_us: int = -1
    resends: int = 0  # samples sent again
    duplicates: int = 0  # answers (with their batch) dropped: their sample was answered already

    def due_time(self, stamp_us: int) -> int:
        return stamp_us + self.latency_us

    def sample_sent(self, stamp_us: int, message=None) -> None:
        self.outstanding.append(stamp_us)
        if message is not None:
            self.samples[stamp_us] = message

    def awaited_sample(self):
        """The oldest unanswered sample's message (to send again), or None."""
        return self.samples.get(self.outstanding[0]) if self.outstanding else None

    def receive(self, msg) -> None:
        """A message from the client: part of the current batch; an answer closes it."""
        self.pending.append(msg)
        stamp = answer_stamp_us(msg) if msg.get_type() in ANSWER_TYPES else None
        if stamp is None:
            return
        if stamp <= self.last_answered_us:  # a copy of an answer already taken (its sample went twice)
            self.pending = []
            self.duplicates += 1
            return
        while self.outstanding and self.outstanding[0] < stamp:
            self.samples.pop(self.outstanding.popleft(), None)  # an older sample left unanswered: covered
        if self.outstanding and self.outstanding[0] == stamp:
            self.samples.pop(self.outstanding.popleft(), None)
            self.last_answered_us = stamp
            self.answered += 1
            self.batches.append((self.due_time(stamp), self.pending))
            self.pending = []
        # an answer for a sample we never sent (or a duplicate) is applied with the next real one

    def waiting_for(self, tick_us: int) -> bool:
        """True while a sample due at or before this tick is unanswered."""
        return bool(self.outstanding) and self.due_time(self.outstanding[0]) <= tick_us

    def due_batches(self, tick_us: int) -> list:
        out = []
        while self.batches and self.batches[0][0] <= tick_us:
            out.extend(self.batches.popleft()[1])
        return out

    def drain(self) -> list:
        """Everything still held (when the client leaves): applied at once."""
        out = [m for _, batch in self.batches for m in batch] + self.pending
        self.batches.clear()
        self.pending = []
        self.outstanding.clear()
        self.samples.clear()
        return out
