"""Values made ready for JSON, which has no NaN and no infinity: the truth log's header, the flight
record, the metrics and the recording's messages all write them as null."""

from __future__ import annotations

import math
from typing import Any


def json_ready(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None, dicts and sequences walked (tuples
    become lists, as JSON has only arrays); anything else unchanged."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    return value
