"""Ground truth out of the simulator: the log file of every HIL step and the zenoh stream."""

from __future__ import annotations

import logging
from array import array
from pathlib import Path

from quadpath_interfaces.bus import truth_key
from quadpath_interfaces.truth import STREAM_BATCH_S, TruthLogWriter, encode_truth_batch

log = logging.getLogger(__name__)


class TruthRecorder:
    """Writes each row to the current log (if any) and publishes it on ``quadpath/<vehicle>/truth``,
    in binary batches of about STREAM_BATCH_S of simulated time (quadpath_interfaces.truth).

    ``publish_every`` thins the zenoh stream (1 = every HIL step); the log always has every step."""

    def __init__(self, log_path: Path | None, header: dict, session=None, vehicle: str = "quad",
                 publish_every: int = 1):
        self.header = header
        self.writer = TruthLogWriter(log_path, header) if log_path else None
        self.publisher = session.declare_publisher(truth_key(vehicle)) if session is not None else None
        self.publish_every = max(int(publish_every), 1)
        self.rows = 0
        self._count = 0
        self._batch = array("d")
        self._batch_until = None  # simulated time at which the batch is sent

    def record(self, row) -> None:
        """Log the row now; queue it for the stream, sent by ``publish_pending`` (off the critical path)."""
        if self.writer is not None:
            self.writer.append(row)
        self.rows += 1
        if self.publisher is not None:
            self._count += 1
            if self._count >= self.publish_every:
                self._count = 0
                self._batch.extend(row)
                if self._batch_until is None:
                    self._batch_until = row[0] + STREAM_BATCH_S - 1e-9

    def publish_pending(self, now_s: float | None = None) -> None:
        """Called while the simulator waits for the autopilot: the stream costs no lockstep time.
        Sends the batch once it spans STREAM_BATCH_S (or now, without ``now_s``)."""
        if not self._batch or (now_s is not None and now_s < self._batch_until):
            return
        self.publisher.put(encode_truth_batch(self._batch))
        self._batch = array("d")
        self._batch_until = None

    def flush(self) -> None:
        """Everything recorded so far to the log file and the stream, now (the autopilot went silent:
        the log must be readable to its last step whatever happens to this process next)."""
        if self.writer is not None:
            self.writer.flush()
        if self.publisher is not None:
            self.publish_pending()

    def rotate(self, log_path: Path | None, header_update: dict | None = None) -> None:
        """Close the current log and start another (a campaign's next run)."""
        self.close()
        if header_update:
            self.header = {**self.header, **header_update}
        self.writer = TruthLogWriter(log_path, self.header) if log_path else None
        self.rows = 0

    def close(self) -> None:
        if self.publisher is not None:
            self.publish_pending()
        if self.writer is not None:
            self.writer.close()
