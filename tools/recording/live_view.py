"""The live sink: a Foxglove WebSocket server (``foxglove-sdk``) on 127.0.0.1 only, serving the
same Messages the MCAP file gets (tools.recording.messages).

Every channel of ``TOPICS`` is advertised from the start, so a viewer can subscribe before the
flight; the static path is re-sent to whoever subscribes to it later.  Log times are simulated time,
and the server broadcasts the simulated clock (Capability.Time), so in lockstep the viewer follows
the simulation, however fast it runs.  Nothing a viewer sends reaches the stack: the server takes
no client publishing, parameters or services, and its source only subscribes on zenoh."""

from __future__ import annotations

import logging
import threading

import foxglove
from foxglove import Capability, Channel, Schema
from foxglove.websocket import ServerListener

from quadpath_interfaces.mavlink import LOOPBACK
from tools.recording import LIVE_VIEW_PORT
from tools.recording.bus_source import BusRecording
from tools.recording.json_encoding import encode
from tools.recording.messages import TOPICS, Message
from tools.recording.schemas import SCHEMAS, schema_text

log = logging.getLogger(__name__)

LATCHED = ("/scene/path", "/path")  # published once: kept for late subscribers
TIME_EVERY_NS = 20_000_000  # the clock broadcast, simulated: 50 Hz


class _Subscriptions(ServerListener):
    """Counts the viewers' subscriptions (none: the conversion can rest) and re-sends the latched topics."""

    def __init__(self, view: LiveView):
        self.view = view

    def on_subscribe(self, client, channel) -> None:
        self.view.subscriptions += 1
        self.view.resend(channel.topic)

    def on_unsubscribe(self, client, channel) -> None:
        self.view.subscriptions -= 1


class LiveView:
    """A sink: ``write(Message)`` logs it to its channel (opened on first use for topics outside
    TOPICS, e.g. MAVLink).  ``port`` 0 takes a free one (``self.port`` tells which)."""

    def __init__(self, port: int = LIVE_VIEW_PORT, name: str = "quadpath"):
        self.context = foxglove.Context()
        self._channels: dict[str, Channel] = {}
        self._latched: dict[str, Message] = {}
        self._lock = threading.Lock()
        self._last_time_ns = None
        self.subscriptions = 0
        for topic, schema in TOPICS.items():
            self._channel(topic, schema)
        self.server = foxglove.start_server(name=name, host=LOOPBACK, port=port, context=self.context,
                                            capabilities=[Capability.Time], server_listener=_Subscriptions(self))
        self.port = self.server.port
        self.messages = 0
        log.info("live view on ws://%s:%d", LOOPBACK, self.port)

    def _channel(self, topic: str, schema: str) -> Channel:
        channel = self._channels.get(topic)
        if channel is None:
            data = schema_text(schema) if schema in SCHEMAS else b"{}"
            channel = Channel(topic, schema=Schema(name=schema, encoding="jsonschema", data=data),
                              message_encoding="json", context=self.context)
            self._channels[topic] = channel
        return channel

    @property
    def idle(self) -> bool:
        """No viewer subscribed to anything: a source need not convert the truth for it."""
        return self.subscriptions <= 0

    def write(self, message: Message) -> None:
        with self._lock:
            channel = self._channel(message.topic, message.schema)
            if message.topic in LATCHED:
                self._latched[message.topic] = message
            ns = message.log_time_ns
            if self._last_time_ns is None or ns - self._last_time_ns >= TIME_EVERY_NS:
                self._last_time_ns = ns
                self.server.broadcast_time(ns)
            self.messages += 1
        channel.log(encode(message.body), log_time=ns)

    def resend(self, topic: str) -> None:
        message = self._latched.get(topic)
        if message is not None:
            self._channels[topic].log(encode(message.body), log_time=message.log_time_ns)

    def close(self) -> None:
        self.server.stop()


class LiveViewWatcher:
    """A live view of a running stack, as a watcher of ``tools.flight.fly`` (``poll``, ``close``)."""

    def __init__(self, port: int, endpoint: str, vehicle: str, course=None):
        self.view = LiveView(port)
        self.recording = BusRecording(self.view, endpoint, vehicle, course, every_row=False)

    def poll(self) -> None:
        pass

    def close(self) -> None:
        self.recording.close()
        self.view.close()
