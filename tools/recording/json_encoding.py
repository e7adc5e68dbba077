"""Message bodies as JSON bytes, the one encoding both sinks send (Foxglove reads JSON channels)."""

from __future__ import annotations

import json
import math


def encode(body: dict) -> bytes:
    """JSON without NaN or infinities (JSON has neither; Foxglove's parser refuses them): they become null."""
    try:
        return json.dumps(body, allow_nan=False, separators=(",", ":")).encode()
    except ValueError:
        return json.dumps(_finite(body), separators=(",", ":")).encode()


def _finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value
