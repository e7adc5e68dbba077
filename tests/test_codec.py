"""The fast codec against pymavlink, byte for byte, both ways, for every message it handles."""

from __future__ import annotations

import math
import random
import re
import select
import struct

import pytest

from quadpath_interfaces import codec
from quadpath_interfaces.codec import FAST_MESSAGES, RECORDS, decode_frame, record_for
from quadpath_interfaces.mavlink import LOOPBACK, UdpEndpoint, mavlink

RANGES = {"Q": (0, 2**64 - 1), "q": (-2**63, 2**63 - 1), "I": (0, 2**32 - 1), "i": (-2**31, 2**31 - 1),
          "H": (0, 2**16 - 1), "h": (-2**15, 2**15 - 1), "B": (0, 255), "b": (-128, 127)}


def wire_types(py_class) -> list[str]:
    """One struct code per field value in wire order (arrays expanded)."""
    return [code for count, code in re.findall(r"(\d*)([a-zA-Z])", py_class.unpacker.format[1:])
            for _ in range(int(count or 1))]


def random_args(py_class, rng: random.Random, zero_tail: bool = False) -> list:
    """Constructor arguments (pymavlink order) with every value representable on the wire."""
    codes = iter(wire_types(py_class))
    by_name = {}
    for name, length in zip(py_class.ordered_fieldnames, py_class.array_lengths):
        values = [_value(next(codes), rng) for _ in range(length or 1)]
        by_name[name] = values if length else values[0]
    if zero_tail:  # the last wire fields zero: MAVLink 2 cuts them off the payload
        for name in py_class.ordered_fieldnames[len(py_class.ordered_fieldnames) // 2:]:
            v = by_name[name]
            by_name[name] = [0] * len(v) if isinstance(v, list) else 0
    return [by_name[n] for n in py_class.fieldnames]


def _value(code: str, rng: random.Random):
    if code == "f":
        return struct.unpack("<f", struct.pack("<f", rng.uniform(-1e4, 1e4)))[0]
    if code == "d":
        return rng.uniform(-1e6, 1e6)
    lo, hi = RANGES[code]
    return rng.randint(lo, hi)


def same_values(a, b) -> bool:
    for x, y in zip(a, b):
        if isinstance(x, list):
            if not same_values(x, y):
                return False
        elif not (x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y))):
            return False
    return True


@pytest.mark.parametrize("py_class", FAST_MESSAGES, ids=lambda c: c.msgname)
@pytest.mark.parametrize("zero_tail", [False, True], ids=["full", "truncated"])
def test_every_fast_message_matches_pymavlink_both_ways(py_class, zero_tail):
    rng = random.Random(py_class.id)
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=191)
    record_type = record_for(py_class)
    for trial in range(20):
        args = random_args(py_class, rng, zero_tail)
        mav.seq = trial * 13 % 256
        theirs = py_class(*args).pack(mav)
        ours = record_type(*args).pack(mav.seq, 7, 191)
        assert ours == theirs
        mine = decode_frame(theirs)  # pymavlink's frame, our decoder
        assert type(mine) is record_type
        assert (mine.get_srcSystem(), mine.get_srcComponent(), mine.get_seq()) == (7, 191, mav.seq)
        assert same_values([getattr(mine, n) for n in py_class.fieldnames], args)
        back = mav.decode(bytearray(ours))  # our frame, pymavlink's decoder
        assert same_values([getattr(back, n) for n in py_class.fieldnames], args)


@pytest.mark.parametrize("py_class", FAST_MESSAGES, ids=lambda c: c.msgname)
def test_every_fast_message_is_signed_as_pymavlink_signs_it(py_class):
    """The signed frame byte for byte (flag, CRC over that header, link id, 48-bit timestamp,
    signature), and pymavlink with the key reads ours as good; decode_signed_frame reads it back."""
    rng = random.Random(1000 + py_class.id)
    secret = bytes(rng.randrange(256) for _ in range(32))
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.signing.secret_key, mav.signing.sign_outgoing, mav.signing.link_id = secret, True, 200
    reader = mavlink.MAVLink(None)
    reader.signing.secret_key = secret
    record_type = record_for(py_class)
    timestamp = 0
    for trial in range(10):
        args = random_args(py_class, rng, zero_tail=trial % 2 == 1)
        mav.seq = trial * 29 % 256
        timestamp += rng.randrange(1, 1 << 44)  # rising, as a reader wants them (else a replay)
        mav.signing.timestamp = timestamp
        theirs = py_class(*args).pack(mav)
        ours = record_type(*args).pack_signed(mav.seq, 1, 1, 200, timestamp, secret)
        assert ours == theirs
        back = reader.decode(bytearray(ours))
        assert back.get_signed() and reader.signing.badsig_count == 0
        assert same_values([getattr(back, n) for n in py_class.fieldnames], args)
        mine = codec.decode_signed_frame(ours)
        assert type(mine) is record_type and mine.get_signed()
        assert same_values([getattr(mine, n) for n in py_class.fieldnames], args)
    assert reader.signing.goodsig_count == 10
    assert not record_type(*args).get_signed()  # built, not packed yet
    record = record_type(*args)
    record.pack(0, 1, 1)
    assert not record.get_signed()


def test_defaults_and_keywords_as_pymavlink():
    short = codec.Odometry(1, 1, 12, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [0.0] * 21, [0.0] * 21)
    assert (short.reset_counter, short.estimator_type, short.quality) == (0, 0, 0)
    assert codec.HilSensor(*([0] * 15), id=3).id == 3
    with pytest.raises(TypeError):
        codec.HilSensor(1, 2)
    with pytest.raises(TypeError):
        codec.HilSensor(*([0] * 15), nonsense=1)


def test_nan_travels_as_pymavlink_sends_it():
    nan_cov = [float("nan")] + [0.0] * 20
    args = (5, 1, 12, 1.0, 2.0, 3.0, [1.0, 0, 0, 0], 0, 0, 0, 0, 0, 0, nan_cov, nan_cov, 0, 6, 100)
    mav = mavlink.MAVLink(None, 1, 200)
    frame = codec.Odometry(*args).pack(0, 1, 200)
    assert frame == mavlink.MAVLink_odometry_message(*args).pack(mav)
    assert math.isnan(decode_frame(frame).pose_covariance[0])


def test_what_it_leaves_to_pymavlink():
    mav = mavlink.MAVLink(None, 1, 1)
    statustext = mavlink.MAVLink_statustext_message(6, b"hello", 0, 0).pack(mav)
    assert decode_frame(statustext) is None  # char fields: not a fast message
    hb = codec.messages.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3)
    signed = bytearray(hb.pack(0, 1, 1))
    signed[2] = mavlink.MAVLINK_IFLAG_SIGNED
    assert decode_frame(bytes(signed) + bytes(13)) is None  # signed frames are checked by pymavlink
    assert decode_frame(b"\xfe\x09" + bytes(15)) is None  # MAVLink 1
    good = bytearray(hb.pack(0, 1, 1))
    good[-1] ^= 0xFF
    with pytest.raises(ValueError, match="CRC"):
        decode_frame(bytes(good))


def test_messages_namespace_stands_records_in_for_pymavlink_classes():
    assert codec.messages.MAVLink_odometry_message is codec.Odometry
    assert codec.messages.MAVLink_statustext_message is mavlink.MAVLink_statustext_message
    assert set(RECORDS) == {c.id for c in FAST_MESSAGES}


def test_endpoint_sends_records_and_pymavlink_messages_in_one_batched_datagram():
    """A receiver reads records and pymavlink messages from one datagram, in order, with the link's
    sequence numbers."""
    rx = UdpEndpoint((LOOPBACK, 0), None, 9, 9, name="rx")
    tx = UdpEndpoint((LOOPBACK, 0), (LOOPBACK, rx.local_port), 1, 200, latch=False, name="tx")
    try:
        msgs = [codec.HilSensor(*range(1, 16)),
                mavlink.MAVLink_statustext_message(6, b"between", 0, 0),
                codec.HilActuatorControls(42, [0.5] * 16, 129, 1)]
        tx.send_all(msgs)
        assert select.select([rx.sock], [], [], 2.0)[0]
        got = rx.receive()
        assert [m.get_type() for m in got] == ["HIL_SENSOR", "STATUSTEXT", "HIL_ACTUATOR_CONTROLS"]
        assert [m.get_seq() for m in got] == [0, 1, 2]
        assert got[2].controls == [0.5] * 16 and got[2].mode == 129
        assert got[0].xacc == 2.0 and got[0].fields_updated == 15
    finally:
        rx.close()
        tx.close()
