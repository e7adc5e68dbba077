"""A fast MAVLink 2 codec for the messages that stream every tick.

pymavlink builds a Python object per message and walks its fields one by one, on both sides: on
this 2-core machine an ODOMETRY costs ~14 µs to build, ~60 µs to pack and ~80 µs to decode, which
is more than the four physics steps of a lockstep tick.  The wire format itself is simple: a
MAVLink 2 frame is a 10-byte header, the payload (fields sorted by size, trailing zero bytes cut),
and a CRC-16/MCRF4XX over header[1:] + payload + the message's CRC_EXTRA byte.

So for the messages listed in ``FAST_MESSAGES`` each message type gets a ``Record`` class, built from
pymavlink's own description of the message (field names and order, array lengths, CRC_EXTRA and the
payload's ``struct`` format), whose instances read like pymavlink's messages (same field names,
``get_type()``, ``get_srcSystem()`` …) and that packs and unpacks with one precompiled ``struct``
call.  The bytes are the same as pymavlink's (tests/test_codec.py checks every message both ways).
They are signed here too (MAVLink 2 signing: the SIGNED incompat flag, the CRC over that header, then
link id, a 48-bit timestamp and the first 6 bytes of SHA-256(secret + the frame so far)); pymavlink
signs the same way at 2.2-2.4 times the cost (tools/signing_cost.py).  Everything else goes through pymavlink.
"""

from __future__ import annotations

import hashlib
import inspect
import struct
from typing import Any, ClassVar

from pymavlink.dialects.v20 import common as mavlink

try:
    from fastcrc.crc16 import mcrf4xx  # what pymavlink itself uses when present (it depends on it)
except ImportError:  # pragma: no cover - pymavlink's pure-Python CRC as the fallback
    def mcrf4xx(data, initial: int = 0xFFFF) -> int:
        crc = mavlink.x25crc()
        crc.crc = initial
        crc.accumulate(bytes(data))
        return crc.crc

MAGIC_V2 = mavlink.PROTOCOL_MARKER_V2
HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, msgid (24 bits)
HEADER_LEN = HEADER.size
CRC = struct.Struct("<H")
SIGNED_FLAG = mavlink.MAVLINK_IFLAG_SIGNED
SIGNATURE_BLOCK_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN  # link id (1) + timestamp (6) + signature (6)
SIGNATURE_LEN = 6
SIGNATURE_HEAD = struct.Struct("<BQ")  # link id, timestamp: its first 7 bytes (the timestamp's low 48 bits)

#: Messages decoded and encoded here: the lockstep's critical path (simulator <-> autopilot <->
#: guidance) and the telemetry streamed at tens of Hz.  Only numeric fields (no char arrays).
FAST_MESSAGES = (
    mavlink.MAVLink_hil_sensor_message,
    mavlink.MAVLink_hil_gps_message,
    mavlink.MAVLink_hil_state_quaternion_message,
    mavlink.MAVLink_hil_actuator_controls_message,
    mavlink.MAVLink_odometry_message,
    mavlink.MAVLink_set_position_target_local_ned_message,
    mavlink.MAVLink_set_actuator_control_target_message,
    mavlink.MAVLink_heartbeat_message,
    mavlink.MAVLink_attitude_message,
    mavlink.MAVLink_attitude_quaternion_message,
    mavlink.MAVLink_local_position_ned_message,
    mavlink.MAVLink_global_position_int_message,
    mavlink.MAVLink_position_target_local_ned_message,
    mavlink.MAVLink_attitude_target_message,
    mavlink.MAVLink_gps_raw_int_message,
    mavlink.MAVLink_sys_status_message,
    mavlink.MAVLink_extended_sys_state_message,
    mavlink.MAVLink_vfr_hud_message,
    mavlink.MAVLink_battery_status_message,
    mavlink.MAVLink_mission_current_message,
)


class Record:
    """One MAVLink message as plain attributes, with pymavlink's accessors.

    Subclasses, one per message type, are made by ``record_class``; construct them with the same
    arguments, in the same order, as the pymavlink message class."""

    __slots__ = ("_src_system", "_src_component", "_seq", "_msgbuf")
    msg_id: ClassVar[int]
    msgname: ClassVar[str]
    crc_extra: ClassVar[int]
    fieldnames: ClassVar[tuple[str, ...]]
    payload_struct: ClassVar[struct.Struct]
    pymavlink_class: ClassVar[type]
    _extra_byte: ClassVar[bytes]

    # --- pymavlink's accessors --------------------------------------------------------------------
    def get_type(self) -> str:
        return self.msgname

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's name
        return self.msg_id

    def get_srcSystem(self) -> int:  # noqa: N802
        return self._src_system

    def get_srcComponent(self) -> int:  # noqa: N802
        return self._src_component

    def get_seq(self) -> int:
        return self._seq

    def get_signed(self) -> bool:
        buf = self._msgbuf
        return buf is not None and bool(buf[2] & SIGNED_FLAG)

    def get_fieldnames(self) -> tuple[str, ...]:
        return self.fieldnames

    def get_msgbuf(self) -> bytes | None:
        """The frame as received or last packed."""
        return self._msgbuf

    def to_dict(self) -> dict[str, Any]:
        out = {"mavpackettype": self.msgname}
        for name in self.fieldnames:
            out[name] = getattr(self, name)
        return out

    def __repr__(self) -> str:
        fields = ", ".join(f"{n}: {getattr(self, n)}" for n in self.fieldnames)
        return f"{self.msgname} {{{fields}}}"

    def __eq__(self, other) -> bool:
        if not hasattr(other, "get_type") or other.get_type() != self.msgname:
            return NotImplemented
        return all(getattr(self, n) == getattr(other, n) for n in self.fieldnames)

    __hash__ = None

    # --- the wire ---------------------------------------------------------------------------------
    def payload(self) -> bytes:
        """The MAVLink 2 payload: fields in wire order, trailing zero bytes cut (at least one byte)."""
        raise NotImplementedError  # written per message by record_class

    def pack(self, seq: int, system: int, component: int) -> bytes:
        """The whole unsigned MAVLink 2 frame."""
        frame = self._frame(0, seq, system, component)
        self._msgbuf = frame
        return frame

    def pack_signed(self, seq: int, system: int, component: int, link_id: int, timestamp: int,
                    secret: bytes) -> bytes:
        """The whole signed MAVLink 2 frame: ``timestamp`` in the wire's 10 µs ticks (48 bits)."""
        body = self._frame(SIGNED_FLAG, seq, system, component) + SIGNATURE_HEAD.pack(link_id, timestamp)[:7]
        frame = body + hashlib.sha256(secret + body).digest()[:SIGNATURE_LEN]
        self._msgbuf = frame
        return frame

    def _frame(self, incompat: int, seq: int, system: int, component: int) -> bytes:
        """Header, payload and CRC (which covers the header from its length byte on)."""
        payload = self.payload()
        mid = self.msg_id
        head = HEADER.pack(MAGIC_V2, len(payload), incompat, 0, seq, system, component, mid & 0xFFFF, mid >> 16)
        crc = mcrf4xx(self._extra_byte, mcrf4xx(payload, mcrf4xx(memoryview(head)[1:])))
        self._seq, self._src_system, self._src_component = seq, system, component
        return head + payload + CRC.pack(crc)

    def to_pymavlink(self):
        """The same message as a pymavlink object (for signing, or code that wants one)."""
        return self.pymavlink_class(*(getattr(self, n) for n in self.fieldnames))

    @classmethod
    def unpack(cls, frame) -> Record:
        """Decode an unsigned MAVLink 2 frame of this type whose length and CRC were checked."""
        unpacker = cls.payload_struct
        size = unpacker.size
        if len(frame) == HEADER_LEN + size + 2:  # the whole payload: read it in place
            values = unpacker.unpack_from(frame, HEADER_LEN)
        else:  # trailing zeros were cut (or it does not fit, which unpack refuses)
            payload = bytes(frame[HEADER_LEN:-2])
            if len(payload) < size:
                payload += bytes(size - len(payload))
            values = unpacker.unpack(payload)
        rec = cls._from_values(values)
        rec._seq, rec._src_system, rec._src_component = frame[4], frame[5], frame[6]
        rec._msgbuf = frame
        return rec


# Each record class gets three short methods written out for its fields, as pymavlink's generated
# dialect does and for the same reason: a loop over field names costs several times more per call.
_METHODS = """
def __init__(self, {params}):
    {assign_args}
    self._src_system = self._src_component = self._seq = 0
    self._msgbuf = None

def payload(self):
    return _pack({wire_values}).rstrip(b"\\0") or b"\\0"

@classmethod
def _from_values(cls, v):
    rec = _new(cls)
    {assign_values}
    return rec
"""


def record_class(py_class: type) -> type[Record]:
    """A ``Record`` subclass for one pymavlink message class, from its metadata."""
    fmt = py_class.unpacker.format
    if "s" in fmt:
        raise ValueError(f"{py_class.msgname}: char fields are left to pymavlink")
    names = list(py_class.fieldnames)
    signature = list(inspect.signature(py_class.__init__).parameters.values())[1:]
    namespace: dict[str, Any] = {"_pack": struct.Struct(fmt).pack, "_new": object.__new__}
    params = []
    for i, p in enumerate(signature):
        if p.default is inspect.Parameter.empty:
            params.append(p.name)
        else:
            namespace[f"_default{i}"] = p.default
            params.append(f"{p.name}=_default{i}")
    wire, first, positions = [], 0, {}
    for name, length in zip(py_class.ordered_fieldnames, py_class.array_lengths):
        wire.append(f"*self.{name}" if length else f"self.{name}")
        positions[name] = f"list(v[{first}:{first + length}])" if length else f"v[{first}]"
        first += length or 1
    code = _METHODS.format(params=", ".join(params),
                           assign_args="\n    ".join(f"self.{n} = {n}" for n in names),
                           wire_values=", ".join(wire),
                           assign_values="\n    ".join(f"rec.{n} = {positions[n]}" for n in names))
    exec(code, namespace)  # noqa: S102 - our own template, filled with pymavlink's field names
    attrs = {
        "__slots__": tuple(names),
        "__init__": namespace["__init__"],
        "payload": namespace["payload"],
        "_from_values": namespace["_from_values"],
        "msg_id": py_class.id,
        "msgname": py_class.msgname,
        "crc_extra": py_class.crc_extra,
        "_extra_byte": bytes((py_class.crc_extra,)),
        "fieldnames": tuple(names),
        "payload_struct": struct.Struct(fmt),
        "pymavlink_class": py_class,
    }
    name = "".join(part.capitalize() for part in py_class.msgname.split("_"))
    return type(name, (Record,), attrs)


RECORDS: dict[int, type[Record]] = {cls.id: record_class(cls) for cls in FAST_MESSAGES}


def record_for(py_class: type) -> type[Record]:
    """The record class standing for a pymavlink message class (it must be in FAST_MESSAGES)."""
    return RECORDS[py_class.id]


def decode_frame(frame) -> Record | None:
    """A fast-path message from one whole MAVLink 2 frame, or None if it is not one of ours (another
    id, MAVLink 1, signed, or a length that does not add up).  Raises ValueError on a bad CRC."""
    if len(frame) < HEADER_LEN + 2 or frame[0] != MAGIC_V2 or frame[2] != 0:
        return None
    cls = RECORDS.get(frame[7] | frame[8] << 8 | frame[9] << 16)
    if cls is None or len(frame) != HEADER_LEN + frame[1] + 2:
        return None
    crc = mcrf4xx(cls._extra_byte, mcrf4xx(memoryview(frame)[1:-2]))
    if crc != frame[-2] | frame[-1] << 8:
        raise ValueError(f"bad CRC in {cls.msgname}")
    return cls.unpack(frame)


def decode_signed_frame(frame) -> Record | None:
    """``decode_frame`` for a signed frame (its signature is the caller's to check): a fast-path
    message, or None.  Raises ValueError on a bad CRC.  The record keeps the whole frame as its buffer."""
    if len(frame) < HEADER_LEN + 2 + SIGNATURE_BLOCK_LEN or frame[0] != MAGIC_V2 or frame[2] != SIGNED_FLAG:
        return None
    cls = RECORDS.get(frame[7] | frame[8] << 8 | frame[9] << 16)
    end = HEADER_LEN + frame[1] + 2
    if cls is None or len(frame) != end + SIGNATURE_BLOCK_LEN:
        return None
    crc = mcrf4xx(cls._extra_byte, mcrf4xx(memoryview(frame)[1:end - 2]))
    if crc != frame[end - 2] | frame[end - 1] << 8:
        raise ValueError(f"bad CRC in {cls.msgname}")
    rec = cls.unpack(frame[:end])
    rec._msgbuf = frame
    return rec


# The hot messages by name, for the programs: build like pymavlink (same arguments).
HilSensor = record_for(mavlink.MAVLink_hil_sensor_message)
HilGps = record_for(mavlink.MAVLink_hil_gps_message)
HilStateQuaternion = record_for(mavlink.MAVLink_hil_state_quaternion_message)
HilActuatorControls = record_for(mavlink.MAVLink_hil_actuator_controls_message)
Odometry = record_for(mavlink.MAVLink_odometry_message)
SetPositionTargetLocalNed = record_for(mavlink.MAVLink_set_position_target_local_ned_message)
SetActuatorControlTarget = record_for(mavlink.MAVLink_set_actuator_control_target_message)


class _Messages:
    """``messages.MAVLink_attitude_message(...)``: the dialect's message classes by their pymavlink
    names, with the record standing in wherever there is one — a sender switches by one word."""

    def __getattr__(self, name: str):
        py_class = getattr(mavlink, name)
        record = RECORDS.get(getattr(py_class, "id", None))
        value = record if record is not None and record.pymavlink_class is py_class else py_class
        setattr(self, name, value)
        return value


messages = _Messages()
