"""A telemetry log (.tlog) of one link, both directions, in the format ground stations write and
pymavlink's ``mavlogdump.py`` reads: for each message an 8-byte big-endian timestamp (µs since the
Unix epoch, wall clock: a tlog is a record of what a ground station saw, when) followed by the raw
MAVLink frame.  Datagrams that pack several frames are split, one record per frame.
"""

from __future__ import annotations

import logging
import struct
import time
from collections.abc import Iterator
from pathlib import Path

from quadpath_interfaces.mavlink import MAX_DATAGRAMS_PER_READ, UdpEndpoint, frame_length

log = logging.getLogger(__name__)

TIMESTAMP = struct.Struct(">Q")
FLUSH_EVERY_S = 1.0  # wall s: a killed process still leaves a log that reads to within a second


def frames(data: bytes) -> Iterator[bytes]:
    """The MAVLink frames packed in one outgoing datagram (it holds whole frames only)."""
    i = 0
    while (n := frame_length(data, i)) is not None:
        yield data[i:i + n]
        i += n


class TelemetryLog:
    def __init__(self, path: Path | str):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")  # noqa: SIM115 - open for the link's life, closed by close()
        self._flushed = time.monotonic()
        self.records = 0

    def record(self, frame: bytes) -> None:
        if self._fh is None:
            return
        self._fh.write(TIMESTAMP.pack(int(time.time() * 1e6)) + frame)
        self.records += 1
        now = time.monotonic()
        if now - self._flushed >= FLUSH_EVERY_S:
            self._fh.flush()
            self._flushed = now

    def record_datagram(self, data: bytes) -> None:
        for frame in frames(data):
            self.record(frame)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
            log.info("telemetry log %s: %d messages", self.path, self.records)


class RecordingEndpoint(UdpEndpoint):
    """A UdpEndpoint whose traffic, both ways, also goes to a telemetry log."""

    def __init__(self, *args, tlog: TelemetryLog, **kwargs):
        super().__init__(*args, **kwargs)
        self.tlog = tlog

    def write(self, data: bytes) -> None:
        if self.remote is not None:  # what is not sent is not logged
            self.tlog.record_datagram(bytes(data))
        super().write(data)

    def receive_with_sender(self, max_datagrams: int = MAX_DATAGRAMS_PER_READ) -> list:
        received = super().receive_with_sender(max_datagrams)
        for msg, _ in received:
            self.tlog.record(bytes(msg.get_msgbuf()))
        return received

    def close(self) -> None:
        super().close()
        self.tlog.close()
