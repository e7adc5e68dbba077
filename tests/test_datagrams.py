"""Received datagrams are cut into frames by their headers before anything is decoded (DESIGN §9):
garbage between frames is skipped whole, a bad frame is dropped whole, a cut-off frame is garbage,
and the valid frames around them still come through."""

from __future__ import annotations

from quadpath_interfaces.mavlink import UdpEndpoint, split_frames
from quadpath_interfaces.mavlink import mavlink as M

SENDER = M.MAVLink(None, 255, 190)


def frame(msg) -> bytes:
    return bytes(msg.pack(SENDER))


HEARTBEAT = frame(M.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
COMMAND = frame(M.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))


def test_a_datagram_is_cut_at_frame_boundaries_and_garbage_is_counted():
    frames, garbage = split_frames(b"junk" + HEARTBEAT + b"\x00\x01" + COMMAND)
    assert frames == [HEARTBEAT, COMMAND] and garbage == 2
    assert split_frames(HEARTBEAT + COMMAND[:5]) == ([HEARTBEAT], 1)  # cut off by the datagram's end
    assert split_frames(b"") == ([], 0)
    bad_flags = bytearray(HEARTBEAT)
    bad_flags[2] = 0x80  # an incompatibility flag nobody defined
    assert split_frames(bytes(bad_flags) + COMMAND) == ([COMMAND], 1)


def test_only_valid_frames_are_decoded():
    endpoint = UdpEndpoint(None, None, 1, 1)
    try:
        bad_crc = COMMAND[:-1] + bytes([COMMAND[-1] ^ 0xFF])
        msgs = endpoint._decode_datagram(b"\x01\x02" + bad_crc + HEARTBEAT + bytes(range(40)) + COMMAND)
        assert [m.get_type() for m in msgs] == ["HEARTBEAT", "COMMAND_LONG"]
        assert endpoint.rx_messages == 2 and endpoint.rx_dropped >= 2
    finally:
        endpoint.close()
