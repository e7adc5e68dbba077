"""A link's MAVLink traffic as Messages: every frame decoded to a typed record on
``/mavlink/<link>/<MESSAGE_NAME>`` (pymavlink's fields) and kept raw on ``/mavlink/<link>/raw``.

A .tlog stamps frames with the wall clock (autopilot.tlog); the MCAP's log time is simulated time.
The vehicle's own messages that carry ``time_boot_ms`` are stamped with the autopilot's clock, the
simulated one, so they are the anchors: a frame's simulated time is the wall-to-simulated map
interpolated between the anchors around it (a frame with its own stamp gets that stamp exactly)."""

from __future__ import annotations

import logging
import struct
from collections.abc import Iterator
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from autopilot.tlog import TIMESTAMP
from quadpath_interfaces.mavlink import COMP_AUTOPILOT, frame_length
from tools.recording.messages import MAVLINK_RAW, MAVLINK_TYPED, Message, time_ns

log = logging.getLogger(__name__)


def read_tlog(path: str | Path) -> Iterator[tuple[int, bytes]]:
    """(wall µs, frame) of every record of a .tlog; a record cut short by a killed process ends it."""
    raw = Path(path).read_bytes()
    i = 0
    while i + TIMESTAMP.size < len(raw):
        (wall_us,) = TIMESTAMP.unpack_from(raw, i)
        n = frame_length(raw, i + TIMESTAMP.size)
        if n is None or i + TIMESTAMP.size + n > len(raw):
            return
        yield wall_us, raw[i + TIMESTAMP.size:i + TIMESTAMP.size + n]
        i += TIMESTAMP.size + n


_PARSER = mavlink.MAVLink(None)  # decode() of a whole frame keeps no state between frames


def decode(frame: bytes):
    """The pymavlink message of one whole frame (``decode``, not the byte-by-byte parser: three times
    faster), or None (unknown id, bad CRC, a truncated frame: kept raw only)."""
    try:
        return _PARSER.decode(bytearray(frame))
    except (mavlink.MAVError, struct.error, IndexError, KeyError):
        return None


def from_vehicle(msg, system_id: int) -> bool:
    return msg is not None and msg.get_srcSystem() == system_id and msg.get_srcComponent() == COMP_AUTOPILOT


def vehicle_time_s(msg, system_id: int) -> float | None:
    """The simulated time the vehicle stamped ``msg`` with, if it did: time_boot_ms (most telemetry) or
    ODOMETRY's time_usec (the API link's state stream carries only that)."""
    if not from_vehicle(msg, system_id):
        return None
    if hasattr(msg, "time_boot_ms"):
        return msg.time_boot_ms * 1e-3
    if msg.get_type() == "ODOMETRY":
        return msg.time_usec * 1e-6
    return None


def tlog_messages(path: str | Path, link: str = "gcs", system_id: int = 1) -> list[Message]:
    """Every frame of a .tlog as Messages on simulated time, in time order."""
    records = [(wall_us, frame, decode(frame)) for wall_us, frame in read_tlog(path)]
    stamps = [vehicle_time_s(msg, system_id) for _, _, msg in records]
    anchors = [(wall_us, t) for (wall_us, _, _), t in zip(records, stamps) if t is not None]
    if not anchors:
        log.warning("%s: no message carries the vehicle's time; its frames are left out", path)
        return []
    wall = np.array([a[0] for a in anchors], dtype=float)
    sim = np.maximum.accumulate(np.array([a[1] for a in anchors]))  # a late, older stamp must not go back
    out = []
    for (wall_us, frame, msg), own in zip(records, stamps):
        t = own if own is not None else float(np.interp(wall_us, wall, sim))
        out += frame_messages(frame, msg, t, link, system_id)
    out.sort(key=lambda m: m.log_time_ns)
    return out


def frame_messages(frame: bytes, msg, t: float, link: str, system_id: int) -> list[Message]:
    ns = time_ns(t)
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16 if frame[0] == mavlink.PROTOCOL_MARKER_V2 else frame[5]
    name = msg.get_type() if msg is not None else f"UNKNOWN_{msgid}"
    raw = Message(f"/mavlink/{link}/raw", MAVLINK_RAW, ns, {"msgid": msgid, "name": name,
                                                              "from_vehicle": msg is not None and
                                                              msg.get_srcSystem() == system_id,
                                                              "frame_hex": frame.hex()})
    if msg is None:
        return [raw]
    typed = {k: _plain(v) for k, v in msg.to_dict().items()}
    typed["src_system"], typed["src_component"] = msg.get_srcSystem(), msg.get_srcComponent()
    return [Message(f"/mavlink/{link}/{name}", MAVLINK_TYPED, ns, typed), raw]


def _plain(value):
    """JSON-friendly field values: byte strings as hex."""
    if isinstance(value, (bytes, bytearray)):
        return value.hex()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value
