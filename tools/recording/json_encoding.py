"""Message bodies as JSON bytes, the one encoding both sinks send (Foxglove reads JSON channels)."""

from __future__ import annotations

import json

from quadpath_interfaces.json_values import json_ready


def encode(body: dict) -> bytes:
    """JSON without NaN or infinities (JSON has neither; Foxglove's parser refuses them): they become null."""
    try:
        return json.dumps(body, allow_nan=False, separators=(",", ":")).encode()
    except ValueError:
        return json.dumps(json_ready(body), separators=(",", ":")).encode()
