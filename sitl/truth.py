"""Ground truth out of the simulator: the log file of every HIL step and the zenoh stream."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from quadpath_interfaces.bus import truth_key
from quadpath_interfaces.truth import TruthLogWriter, truth_sample

log = logging.getLogger(__name__)


class TruthRecorder:
    """Writes each row to the current log (if any) and publishes it on ``quadpath/<vehicle>/truth``.

    ``publish_every`` thins the zenoh stream (1 = every HIL step); the log always has every step."""

    def __init__(self, log_path: Path | None, header: dict, session=None, vehicle: str = "quad",
                 publish_every: int = 1):
        self.header = header
        self.writer = TruthLogWriter(log_path, header) if log_path else None
        self.publisher = session.declare_publisher(truth_key(vehicle)) if session is not None else None
        self.publish_every = max(int(publish_every), 1)
        self.rows = 0
        self._count = 0
        self._pending = None

    def record(self, row) -> None:
        """Log the row now; publish it on zenoh at the next ``publish_pending`` (off the critical path)."""
        if self.writer is not None:
            self.writer.append(row)
        self.rows += 1
        if self.publisher is not None:
            self._count += 1
            if self._count >= self.publish_every:
                self._count = 0
                self._pending = row

    def publish_pending(self) -> None:
        """Called while the simulator waits for the autopilot: the stream costs no lockstep time."""
        if self._pending is not None:
            self.publisher.put(json.dumps(truth_sample(self._pending)))
            self._pending = None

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
