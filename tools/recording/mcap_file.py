"""The MCAP sink: Messages into one file with the ``mcap`` library's writer (zstd chunks, indexed),
JSON-encoded channels with JSON-Schema schemas named as Foxglove's well-known types."""

from __future__ import annotations

import threading
from pathlib import Path

from mcap.writer import CompressionType, Writer

from tools.recording.json_encoding import encode
from tools.recording.messages import Message
from tools.recording.schemas import SCHEMAS, schema_text

PROFILE = ""  # MCAP's profile field: none of the registered ones (ros1, ros2) applies to JSON channels
LIBRARY = "quadpath"


class McapFile:
    """Opens channels as topics first appear; thread-safe (zenoh delivers on its own threads)."""

    def __init__(self, path: str | Path, metadata: dict[str, str] | None = None):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")  # noqa: SIM115 - open for the recording's life, closed by close()
        self._writer = Writer(self._fh, compression=CompressionType.ZSTD)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        if metadata:
            self._writer.add_metadata("quadpath", {k: str(v) for k, v in metadata.items()})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._lock = threading.Lock()
        self.messages = 0
        self.closed = False

    def _channel(self, topic: str, schema: str) -> int:
        channel = self._channels.get(topic)
        if channel is None:
            if schema not in self._schemas:
                data = schema_text(schema) if schema in SCHEMAS else b""
                self._schemas[schema] = self._writer.register_schema(schema, "jsonschema", data)
            channel = self._channels[topic] = self._writer.register_channel(topic, "json", self._schemas[schema])
            self._sequence[channel] = 0
        return channel

    def write(self, message: Message) -> None:
        with self._lock:
            if self.closed:
                return
            channel = self._channel(message.topic, message.schema)
            self._sequence[channel] += 1
            self._writer.add_message(channel, message.log_time_ns, encode(message.body), message.log_time_ns,
                                     self._sequence[channel])
            self.messages += 1

    def write_all(self, messages) -> None:
        for message in messages:
            self.write(message)

    def close(self) -> None:
        with self._lock:
            if not self.closed:
                self.closed = True
                self._writer.finish()
                self._fh.close()
