"""MAVLink 2 signing, without processes: the key file (PX4's 40 bytes, 0600, atomic), the timestamp
epoch, the per-link policy (what is accepted unsigned, bad signatures, replays) against pymavlink's
own signing, the endpoint's counters, and the autopilot's SETUP_SIGNING rules."""

from __future__ import annotations

import os
import stat
import struct
import time

import pytest
from pymavlink import mavutil

from autopilot.links import Ids, Link
from autopilot.signing import SigningControl
from quadpath_interfaces import signing as S
from quadpath_interfaces.mavlink import LOOPBACK, UdpEndpoint, mavlink
from quadpath_interfaces.signing import LinkSigning, Rejection, SigningClock, SigningKey

M = mavlink
KEY = SigningKey(bytes(range(32)), 1000)
OTHER = SigningKey(bytes(range(1, 33)), 1000)


def pymavlink_sender(key: SigningKey | None, link_id: int = 7, system: int = 255, component: int = 190,
                     timestamp: int | None = None) -> M.MAVLink:
    """A pymavlink MAVLink object signing as a ground station does (mavutil's setup_signing)."""
    mav = M.MAVLink(None, srcSystem=system, srcComponent=component)
    if key is not None:
        mav.signing.secret_key = key.secret
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = S.timestamp_now() if timestamp is None else timestamp
    return mav


def command_frame(mav: M.MAVLink) -> bytes:
    return M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav)


def heartbeat_frame(mav: M.MAVLink) -> bytes:
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3).pack(mav)


# --- the key file -----------------------------------------------------------------------------------
def test_the_key_file_is_the_secret_then_a_little_endian_timestamp(tmp_path):
    path = tmp_path / "keys" / "signing.key"
    S.write_key(path, KEY)
    data = path.read_bytes()
    assert len(data) == 40 and data[:32] == KEY.secret and struct.unpack("<Q", data[32:]) == (1000,)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert S.read_key(path) == KEY


def test_writing_is_atomic_a_failed_write_leaves_the_old_key(tmp_path, monkeypatch):
    path = tmp_path / "signing.key"
    S.write_key(path, KEY)

    def broken(fd, data):
        raise OSError("disk full")

    monkeypatch.setattr(S.os, "write", broken)
    with pytest.raises(OSError):
        S.write_key(path, OTHER)
    monkeypatch.undo()
    assert S.read_key(path) == KEY
    assert sorted(p.name for p in tmp_path.iterdir()) == ["signing.key"]  # no temporary file left behind


def test_no_file_or_the_all_zero_key_is_no_key_and_a_truncated_file_is_an_error(tmp_path):
    assert S.read_key(tmp_path / "absent") is None
    S.write_key(tmp_path / "zero", S.DISABLED)
    assert S.read_key(tmp_path / "zero") is None
    (tmp_path / "short").write_bytes(bytes(39))
    with pytest.raises(ValueError, match="40 bytes"):
        S.read_key(tmp_path / "short")
    with pytest.raises(ValueError, match="quadpath keygen"):
        S.load_key_file(tmp_path / "absent")


def test_the_timestamp_counts_10_us_from_2015_as_pymavlink_does():
    assert S.timestamp_now(1_420_070_400) == 0
    assert S.timestamp_now(1_420_070_401.5) == 150_000
    assert S.timestamp_now(0) == 0  # before the epoch: 0, never negative
    now = time.time()
    assert abs(S.timestamp_now(now) - int((now - 1420070400) * 100 * 1000)) <= 1  # mavutil.setup_signing's formula
    key = SigningKey.generate()
    assert len(key.secret) == 32 and abs(key.timestamp - S.timestamp_now()) < S.TICKS_PER_S
    assert "secret" not in repr(key) and str(key.secret) not in repr(key)


def test_keygen_writes_a_random_key_or_mavproxys_from_a_passphrase(tmp_path):
    from tools.cli import main

    assert main(["keygen", str(tmp_path / "a.key")]) == 0
    assert main(["keygen", str(tmp_path / "a.key")]) == 2  # never overwrites a key by surprise
    assert main(["keygen", str(tmp_path / "b.key")]) == 0
    a, b = S.read_key(tmp_path / "a.key"), S.read_key(tmp_path / "b.key")
    assert a.secret != b.secret and stat.S_IMODE((tmp_path / "a.key").stat().st_mode) == 0o600
    assert main(["keygen", str(tmp_path / "a.key"), "--force", "--passphrase", "correct horse"]) == 0
    import hashlib
    assert S.read_key(tmp_path / "a.key").secret == hashlib.sha256(b"correct horse").digest()  # MAVProxy's


def test_the_clock_never_repeats_and_follows_good_signatures():
    clock = SigningClock(S.timestamp_now() + 10 * S.TICKS_PER_S)  # a stored timestamp ahead of the wall
    first = clock.stamp()
    assert clock.stamp() == first + 1
    clock.observe(first + 1000)
    assert clock.stamp() == first + 1001
    clock.observe(1 << 60)  # a SETUP_SIGNING's uint64 beyond the wire's 48 bits is not followed
    assert clock.stamp() == first + 1002


# --- the policy ---------------------------------------------------------------------------------------
def test_signed_frames_pass_and_unsigned_ones_only_for_heartbeat_and_radio_status():
    policy = LinkSigning(KEY.secret, SigningClock(), 0)
    assert policy.check(command_frame(pymavlink_sender(KEY))) is None
    unsigned = pymavlink_sender(None)
    assert policy.check(command_frame(unsigned)) is Rejection.UNSIGNED
    assert policy.check(heartbeat_frame(unsigned)) is None
    radio = M.MAVLink_radio_status_message(200, 190, 100, 10, 10, 0, 0).pack(unsigned)
    assert policy.check(radio) is None
    assert policy.check(command_frame(pymavlink_sender(OTHER))) is Rejection.BAD_SIGNATURE
    assert policy.check(heartbeat_frame(pymavlink_sender(OTHER))) is None  # a heartbeat is welcome anyway


def test_a_replayed_frame_and_a_stale_new_stream_are_refused():
    policy = LinkSigning(KEY.secret, SigningClock(), 0)
    sender = pymavlink_sender(KEY)
    frame = command_frame(sender)
    assert policy.check(frame) is None
    assert policy.check(frame) is Rejection.REPLAY  # not newer than the stream's last
    assert policy.check(command_frame(sender)) is None  # the next one is
    now = S.timestamp_now()
    late = pymavlink_sender(KEY, link_id=8, timestamp=now - 61 * S.TICKS_PER_S)
    assert policy.check(command_frame(late)) is Rejection.REPLAY  # a new stream a minute behind
    recent = pymavlink_sender(KEY, link_id=9, timestamp=now - 50 * S.TICKS_PER_S)
    assert policy.check(command_frame(recent)) is None
    assert policy.check(command_frame(pymavlink_sender(KEY, link_id=7, system=254))) is None  # another stream


def test_a_forged_frame_cannot_lock_a_stream_out():
    """pymavlink (2.4.50) records a stream's timestamp before it compares the signature; we do not."""
    policy = LinkSigning(KEY.secret, SigningClock(), 0)
    sender = pymavlink_sender(KEY)
    assert policy.check(command_frame(sender)) is None
    forged = bytearray(command_frame(pymavlink_sender(KEY, timestamp=(1 << 48) - 2)))
    forged[-1] ^= 0xFF
    assert policy.check(bytes(forged)) is Rejection.BAD_SIGNATURE
    assert policy.check(command_frame(sender)) is None


def test_signed_streaming_messages_decode_on_the_fast_path_as_pymavlink_decodes_them():
    from quadpath_interfaces.codec import decode_frame, decode_signed_frame

    sender = pymavlink_sender(KEY)
    msg = M.MAVLink_odometry_message(123456, 1, 8, 1.0, 2.0, -3.0, [1, 0, 0, 0], 0.1, 0.2, 0.3, 0.01, 0.02, 0.03,
                                     [0.5] + [0] * 20, [0.25] + [0] * 20, 0, 0, 0)
    frame = msg.pack(sender)
    fast = decode_signed_frame(frame)
    reference = M.MAVLink(None).decode(bytearray(frame))
    assert fast is not None and fast == reference and fast.get_msgbuf() == frame
    assert decode_frame(frame) is None  # the unsigned fast path leaves signed frames alone
    assert decode_signed_frame(msg.pack(pymavlink_sender(None))) is None
    assert decode_signed_frame(command_frame(sender)) is None  # not a streaming message: pymavlink's
    broken = bytearray(frame)
    broken[12] ^= 0x01
    with pytest.raises(ValueError, match="CRC"):
        decode_signed_frame(bytes(broken))


# --- the endpoint --------------------------------------------------------------------------------------
@pytest.fixture
def endpoints():
    a = UdpEndpoint((LOOPBACK, 0), None, 1, 1, name="a")
    b = UdpEndpoint((LOOPBACK, 0), (LOOPBACK, a.local_port), 255, 190, name="b")
    a.remote = (LOOPBACK, b.local_port)
    yield a, b
    a.close()
    b.close()


def receive(endpoint: UdpEndpoint, wall_s: float = 1.0) -> list:
    end, out = time.monotonic() + wall_s, []
    while time.monotonic() < end and not out:
        out = endpoint.receive()
    return out


def test_signed_endpoints_talk_and_count_refusals_apart_from_malformed_frames(endpoints):
    a, b = endpoints
    told = []
    a.use_signing(LinkSigning(KEY.secret, SigningClock(), 0))
    a.on_rejected = lambda why, msg_id: told.append((why, msg_id))
    b.send(M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))  # b has no key yet
    b.write(b"\xfd\x01garbage")
    b.send(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    time.sleep(0.05)
    assert [m.get_type() for m in a.receive()] == ["HEARTBEAT"]
    assert a.rx_rejected == {"unsigned": 1, "bad_signature": 0, "replay": 0} and a.rx_dropped == 1
    assert told == [(Rejection.UNSIGNED, M.MAVLINK_MSG_ID_COMMAND_LONG)]
    b.use_signing(LinkSigning(KEY.secret, SigningClock(), S.LINK_ID_GUIDANCE))
    from quadpath_interfaces.codec import messages as F
    b.send(F.MAVLink_set_position_target_local_ned_message(5, 1, 1, 1, 2552, 1, 2, -3, 0, 0, 0, 0, 0, 0, 0, 0))
    got = receive(a)
    assert [m.get_type() for m in got] == ["SET_POSITION_TARGET_LOCAL_NED"] and got[0].x == 1
    a.send(M.MAVLink_statustext_message(4, b"signed back"))
    assert [m.text for m in receive(b)] == ["signed back"]


def test_our_signed_frames_are_pymavlinks_and_pymavlink_reads_them(endpoints):
    a, b = endpoints
    a.use_signing(LinkSigning(KEY.secret, SigningClock(), 3))
    reader = mavutil.mavlink_connection(f"udpin:{LOOPBACK}:0")  # a ground station with the key
    try:
        S.setup_pymavlink_signing(reader, KEY, 9)
        a.remote = reader.port.getsockname()
        a.send(M.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3))
        a.send(M.MAVLink_statustext_message(4, b"hello"))
        msg = reader.recv_match(type="STATUSTEXT", blocking=True, timeout=2.0)
        assert msg is not None and msg.text == "hello"
        assert reader.mav.signing.goodsig_count >= 2 and reader.mav.signing.badsig_count == 0
    finally:
        reader.close()


def test_the_lockstep_client_signs_with_a_key_file(tmp_path):
    from guidance.api import LockstepClient

    S.write_key(tmp_path / "k.key", KEY)
    with LockstepClient("udpin://127.0.0.1:0", signing_key=tmp_path / "k.key") as client:
        signing = client.link.endpoint.signing
        assert signing.secret == KEY.secret and signing.link_id == S.LINK_ID_GUIDANCE
    with pytest.raises(ValueError, match="no signing key"):
        LockstepClient("udpin://127.0.0.1:0", signing_key=tmp_path / "absent.key")


# --- the autopilot's SETUP_SIGNING rules ------------------------------------------------------------------
class Vehicle:
    def __init__(self, tmp_path, key: SigningKey | None):
        self.peer = UdpEndpoint((LOOPBACK, 0), None, 255, 190, name="station")
        self.links = [Link(name, UdpEndpoint((LOOPBACK, 0), (LOOPBACK, self.peer.local_port), 1, 1, name=name))
                      for name in ("gcs", "api")]
        self.peer.remote = (LOOPBACK, self.links[0].endpoint.local_port)
        self.key_file = tmp_path / "vehicle.key"
        self.armed = False
        self.texts = []
        ids = Ids(1, 1)
        self.control = SigningControl(self.links, key, self.key_file, lambda sev, text: self.texts.append(text),
                                      lambda: self.armed, lambda m: ids.named_in(m.target_system, m.target_component))

    def setup(self, new: SigningKey, signed_with: SigningKey | None, target=(1, 1)):
        """A SETUP_SIGNING from the station, through the gcs link's check, to the handler."""
        self.peer.use_signing(None if signed_with is None else LinkSigning(signed_with.secret, SigningClock(), 5))
        self.peer.send(M.MAVLink_setup_signing_message(*target, list(new.secret), new.timestamp))
        for msg in receive(self.links[0].endpoint, 0.3):
            self.control.handle_setup(self.links[0], msg)

    def close(self):
        for link in self.links:
            link.endpoint.close()
        self.peer.close()


@pytest.fixture
def vehicle(tmp_path):
    made = []

    def make(key):
        made.append(Vehicle(tmp_path, key))
        return made[-1]

    yield make
    for v in made:
        v.close()


def test_trust_on_first_use_then_only_a_signed_change(vehicle):
    v = vehicle(None)
    assert not v.control.active
    v.setup(KEY, signed_with=None, target=(2, 1))  # for another vehicle: not ours
    assert not v.control.active
    v.setup(KEY, signed_with=None)  # the first key may come unsigned
    assert v.control.active and S.read_key(v.key_file).secret == KEY.secret
    assert all(link.endpoint.signing is not None for link in v.links)
    v.setup(OTHER, signed_with=None)  # unsigned: the link refuses it
    v.setup(OTHER, signed_with=OTHER)  # signed with the wrong key: refused too
    assert v.control.key.secret == KEY.secret
    assert v.links[0].endpoint.rx_rejected["unsigned"] == 1 and v.links[0].endpoint.rx_rejected["bad_signature"] == 1
    assert v.texts == ["Signing: key set", "Signing: gcs refused unsigned msg 256"]  # told once per link
    v.setup(OTHER, signed_with=KEY)
    assert v.control.key.secret == OTHER.secret and S.read_key(v.key_file).secret == OTHER.secret
    assert v.texts[-1] == "Signing: key changed"


def test_refused_while_armed_and_disabled_by_a_signed_all_zero_key(vehicle):
    v = vehicle(KEY)
    v.armed = True
    v.setup(S.DISABLED, signed_with=KEY)
    assert v.control.active and v.texts == ["Signing: SETUP_SIGNING refused while armed"]
    v.armed = False
    v.setup(S.DISABLED, signed_with=KEY)
    assert not v.control.active and all(link.endpoint.signing is None for link in v.links)
    assert v.key_file.read_bytes() == bytes(40) and S.read_key(v.key_file) is None


def test_the_timestamp_is_kept_at_exit_as_the_larger_of_stored_and_ours(vehicle):
    ahead = SigningKey(KEY.secret, S.timestamp_now() + 3600 * S.TICKS_PER_S)
    v = vehicle(KEY)
    S.write_key(v.key_file, ahead)  # another run left a later timestamp
    v.control.save_timestamp()
    assert S.read_key(v.key_file) == ahead
    os.unlink(v.key_file)
    before = S.timestamp_now()
    v.control.save_timestamp()
    assert S.read_key(v.key_file).timestamp >= before
