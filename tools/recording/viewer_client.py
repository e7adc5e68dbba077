"""A minimal viewer of the live view, speaking the Foxglove WebSocket protocol as the Foxglove app
does: it subscribes to every advertised channel and counts what arrives.  For the tests and the
recording-cost measurement (``websockets`` from PyPI, a test dependency)."""

from __future__ import annotations

import asyncio
import json
import struct
import threading
import time

#: the foxglove-sdk 0.30 server speaks the Foxglove WebSocket protocol as "foxglove.sdk.v1" (what the
#: Foxglove app offers today); the older name is offered too
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


class ViewerClient(threading.Thread):
    """A Foxglove WebSocket protocol client: keeps the advertised channels, subscribes to every one,
    counts the message data per topic."""

    def __init__(self, port: int, wall_s: float = 90.0):
        super().__init__(daemon=True)
        self.port, self.wall_s = port, wall_s
        self.subprotocol = None
        self.channels: dict[int, dict] = {}
        self.received: dict[str, int] = {}
        self.stop = threading.Event()
        self.error = None

    @classmethod
    def watching(cls, port: int, wall_s: float = 90.0) -> ViewerClient:
        """Connected for a whole flight: a tools.flight watcher (``poll``, ``close``)."""
        client = cls(port, wall_s)
        client.start()
        return client

    def poll(self) -> None:
        """A watcher's beat: the client runs on its own thread."""

    def close(self) -> None:
        self.stop.set()
        self.join(10)

    def run(self) -> None:
        try:
            asyncio.run(self._run())
        except Exception as exc:  # reported by the test
            self.error = exc

    async def _run(self) -> None:
        import websockets

        end = time.monotonic() + self.wall_s
        while True:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=SUBPROTOCOLS,
                                              open_timeout=2)
                break
            except OSError:
                if time.monotonic() > end:
                    raise
                await asyncio.sleep(0.1)
        async with ws:
            self.subprotocol = ws.subprotocol
            while not self.stop.is_set() and time.monotonic() < end:
                try:
                    data = await asyncio.wait_for(ws.recv(), 0.2)
                except asyncio.TimeoutError:
                    continue
                if isinstance(data, str):
                    op = json.loads(data)
                    if op.get("op") == "advertise":
                        new = {c["id"]: c for c in op["channels"]}
                        self.channels.update(new)
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": cid, "channelId": cid} for cid in new]}))
                elif data[0] == 1:  # message data: opcode, subscription id u32, log time u64, payload
                    (sub_id,) = struct.unpack_from("<I", data, 1)
                    topic = self.channels[sub_id]["topic"]
                    self.received[topic] = self.received.get(topic, 0) + 1
