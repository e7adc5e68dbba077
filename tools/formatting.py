"""Number cells for every table and sentence the tools print: one formatter, so a missing or
non-finite value looks the same wherever it is shown."""

from __future__ import annotations

import math

MISSING = "–"  # the report's empty cell; the terminal tables pass "-" (plain ASCII)
CM_PER_M = 100.0
MM_PER_M = 1e3
UM_PER_M = 1e6


def is_number(value) -> bool:
    """A finite int or float: what a cell can show as a number."""
    return isinstance(value, (int, float)) and math.isfinite(value)


def number(value, spec: str = ".3g", missing: str = MISSING) -> str:
    """``value`` formatted with ``spec``, or ``missing`` for None, a non-number or a non-finite one."""
    return format(value, spec) if is_number(value) else missing


def distance(value, decimals: int = 2, missing: str = MISSING) -> str:
    """A distance readable from µm to m: ``decimals`` decimals in the largest unit it reaches."""
    if not is_number(value):
        return missing
    if abs(value) >= 1.0:
        return f"{value:.{decimals}f} m"
    if abs(value) >= 0.01:
        return f"{value * CM_PER_M:.{decimals}f} cm"
    if abs(value) >= 1e-4:
        return f"{value * MM_PER_M:.{decimals}f} mm"
    return f"{value * UM_PER_M:.{decimals}f} µm"
