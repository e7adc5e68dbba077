"""MAVLink 2 message signing as PX4 v1.18 does it (reference/signing-failsafes-scale-facts.md §1a, §1c).

A signed frame carries 13 more bytes: the sender's link id, a 48-bit timestamp (10 µs units since
2015-01-01 00:00 UTC) and the first 6 bytes of SHA-256(secret key + the frame up to there).

- **The key file** is PX4's: 40 bytes, the 32-byte secret then the timestamp as a little-endian
  uint64, written atomically (a temporary file, fsync, rename) with mode 0600.  No file, or an
  all-zero key and timestamp, means no key.
- **No key**: nothing is signed and everything is accepted (the links keep their fast codec path).
- **A key**: every frame is signed and every frame received must be signed with it, except HEARTBEAT
  and RADIO_STATUS (PX4's list; its ADS-B and COLLISION exceptions need a traffic link we have not).
- **Replay protection**, per (link id, system, component) stream: a timestamp not newer than the
  stream's last is refused, and so is a new stream more than 60 s behind our clock.

pymavlink (2.4.50 here) signs outgoing frames the way the wire wants, so senders use it
(``UdpEndpoint.use_signing``).  Its checking is not used: it records a stream's timestamp *before*
comparing the signature, so one forged frame with a far-future timestamp would lock a stream out,
and it reports a refusal as a decoding error.  ``LinkSigning.check`` verifies the signature first.
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import logging
import os
import secrets
import struct
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from quadpath_interfaces.codec import SIGNATURE_BLOCK_LEN, SIGNATURE_LEN

log = logging.getLogger(__name__)

EPOCH_2015_UNIX_S = 1_420_070_400  # 2015-01-01 00:00:00 UTC, MAVLink's signing epoch
TICKS_PER_S = 100_000  # the timestamp counts 10 µs
SECRET_LEN = 32
KEY_FILE_LEN = SECRET_LEN + 8
KEY_FILE_MODE = 0o600
TIMESTAMP_LIMIT = 1 << 48  # the wire carries 48 bits
NEW_STREAM_MAX_LAG = 60 * TICKS_PER_S  # a stream first heard more than this behind our clock is a replay

#: accepted unsigned even on a signed link: a radio's status, and HEARTBEAT (so a ground station
#: without the key still sees the vehicle and can be told why nothing else works)
ACCEPTED_UNSIGNED = frozenset({mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_RADIO_STATUS})

#: link ids of quadpath's own senders (each sender signs with its own, so its streams stay apart):
#: the autopilot numbers its links from 0 (gcs, api, extra endpoints) as PX4 numbers its instances
LINK_ID_GUIDANCE = 200
LINK_ID_MISSION_UPLOAD = 201


def timestamp_now(unix_s: float | None = None) -> int:
    """The signing timestamp of ``unix_s`` (default: now): 10 µs ticks since 2015-01-01 UTC."""
    t = time.time() if unix_s is None else unix_s
    return int((max(t, EPOCH_2015_UNIX_S) - EPOCH_2015_UNIX_S) * TICKS_PER_S)


@dataclass(frozen=True)
class SigningKey:
    """A 32-byte secret and the timestamp last used with it."""

    secret: bytes
    timestamp: int = 0

    def __post_init__(self):
        if len(self.secret) != SECRET_LEN:
            raise ValueError(f"a signing key is {SECRET_LEN} bytes, not {len(self.secret)}")
        if not 0 <= self.timestamp < 1 << 64:
            raise ValueError(f"signing timestamp {self.timestamp} is not a uint64")

    @classmethod
    def generate(cls) -> SigningKey:
        return cls(secrets.token_bytes(SECRET_LEN), timestamp_now())

    @classmethod
    def from_passphrase(cls, passphrase: str) -> SigningKey:
        """The key MAVProxy's ``signing setup`` / ``signing key PASSPHRASE`` use: SHA-256 of the words."""
        return cls(hashlib.sha256(passphrase.encode("ascii")).digest(), timestamp_now())

    @classmethod
    def from_bytes(cls, data: bytes) -> SigningKey:
        if len(data) != KEY_FILE_LEN:
            raise ValueError(f"a signing key file is {KEY_FILE_LEN} bytes, not {len(data)}")
        return cls(bytes(data[:SECRET_LEN]), struct.unpack("<Q", data[SECRET_LEN:])[0])

    def to_bytes(self) -> bytes:
        return self.secret + struct.pack("<Q", self.timestamp)

    @property
    def disables(self) -> bool:
        """All zero: SETUP_SIGNING's (and the key file's) way of saying "no key"."""
        return self.timestamp == 0 and not any(self.secret)

    def __repr__(self) -> str:  # never print the secret
        return f"SigningKey(<{SECRET_LEN} bytes>, timestamp={self.timestamp})"


DISABLED = SigningKey(bytes(SECRET_LEN), 0)


def read_key(path: Path | str) -> SigningKey | None:
    """The key in ``path``; None if there is no file or it holds the all-zero key.  Raises ValueError
    for a file that is not 40 bytes (a truncated key must not silently mean "no signing")."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        return None
    try:
        key = SigningKey.from_bytes(data)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    return None if key.disables else key


def write_key(path: Path | str, key: SigningKey) -> None:
    """Write ``key`` to ``path`` atomically with mode 0600: a crash leaves the old file or the new one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)  # created 0600
    try:
        os.fchmod(fd, KEY_FILE_MODE)
        os.write(fd, key.to_bytes())
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        os.unlink(tmp)
        raise
    os.close(fd)
    os.replace(tmp, path)
    try:  # the rename itself survives a power cut only once the directory is on disk
        dir_fd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def load_key_file(path: Path | str | None) -> SigningKey | None:
    """``--signing-key FILE`` for a program that must have a key there: the key, or ValueError."""
    if path is None:
        return None
    key = read_key(path)
    if key is None:
        raise ValueError(f"no signing key in {path} (write one with: quadpath keygen {path})")
    return key


class SigningClock:
    """A program's signing timestamp: never behind the wall clock, never the same twice, and never
    behind a timestamp a good signature showed us (as pymavlink and PX4 do)."""

    def __init__(self, start: int = 0):
        self.last = start

    def now(self) -> int:
        return max(self.last, timestamp_now())

    def stamp(self) -> int:
        """The timestamp for the next signed frame."""
        self.last = max(self.last + 1, timestamp_now())
        return self.last

    def observe(self, timestamp: int) -> None:
        if timestamp < TIMESTAMP_LIMIT:  # a key's uint64 beyond the wire's 48 bits would wrap what we sign
            self.last = max(self.last, timestamp)


class Rejection(enum.Enum):
    """Why a frame was refused; the value is its counter's name."""

    UNSIGNED = "unsigned"
    BAD_SIGNATURE = "bad_signature"
    REPLAY = "replay"

    @property
    def words(self) -> str:
        return {"unsigned": "unsigned", "bad_signature": "badly signed", "replay": "replayed"}[self.value]


def frame_message_id(frame) -> int:
    if frame[0] == mavlink.PROTOCOL_MARKER_V2:
        return frame[7] | frame[8] << 8 | frame[9] << 16
    return frame[5]


def is_signed(frame) -> bool:
    return frame[0] == mavlink.PROTOCOL_MARKER_V2 and bool(frame[2] & mavlink.MAVLINK_IFLAG_SIGNED)


class LinkSigning:
    """One link's signing: the key, our clock (shared by a program's links), this link's id for
    what we sign, and the replay state of every stream heard on the link."""

    def __init__(self, secret: bytes, clock: SigningClock, link_id: int):
        if len(secret) != SECRET_LEN:
            raise ValueError(f"a signing key is {SECRET_LEN} bytes")
        if not 0 <= link_id <= 255:
            raise ValueError(f"link id {link_id} is not a byte")
        self.secret = bytes(secret)
        self.clock = clock
        self.link_id = link_id
        self.streams: dict[tuple[int, int, int], int] = {}

    def check(self, frame) -> Rejection | None:
        """None if this whole, CRC-checked frame may be used; else why it is refused."""
        if is_signed(frame):
            why = self._verify(frame)
            if why is None:
                return None
        else:
            why = Rejection.UNSIGNED
        return None if frame_message_id(frame) in ACCEPTED_UNSIGNED else why

    def _verify(self, frame) -> Rejection | None:
        if len(frame) < mavlink.HEADER_LEN_V2 + 2 + SIGNATURE_BLOCK_LEN:
            return Rejection.BAD_SIGNATURE
        expected = hashlib.sha256(self.secret + bytes(frame[:-SIGNATURE_LEN])).digest()[:SIGNATURE_LEN]
        if not hmac.compare_digest(expected, bytes(frame[-SIGNATURE_LEN:])):
            return Rejection.BAD_SIGNATURE
        link_id = frame[-SIGNATURE_BLOCK_LEN]
        timestamp = int.from_bytes(frame[-SIGNATURE_BLOCK_LEN + 1:-SIGNATURE_LEN], "little")
        stream = (link_id, frame[5], frame[6])
        last = self.streams.get(stream)
        if last is not None:
            if timestamp <= last:
                return Rejection.REPLAY
        elif timestamp + NEW_STREAM_MAX_LAG < self.clock.now():
            return Rejection.REPLAY
        self.streams[stream] = timestamp
        self.clock.observe(timestamp)
        return None


RejectionHook = Callable[[Rejection, int], None]  # (why, message id)


def accept_unsigned(_mav, msg_id: int) -> bool:
    """pymavlink's ``allow_unsigned_callback`` with the autopilot's rule."""
    return msg_id in ACCEPTED_UNSIGNED


def setup_pymavlink_signing(conn, key: SigningKey, link_id: int) -> None:
    """Sign a pymavlink ``mavutil`` connection with ``key`` (a tool talking to a signed stack)."""
    conn.setup_signing(key.secret, sign_outgoing=True, allow_unsigned_callback=accept_unsigned,
                       initial_timestamp=max(key.timestamp, timestamp_now()), link_id=link_id)
