"""How every figure looks: the followers' names and colours, the path's grey, the resolution.

Colours are the paper's for its four followers (captions of Figs 8 and 11): Backstepping red,
Feedback Linearisation blue, 3D-NLGL purple, 3D Carrot-Chasing green; any other follower gets a
fixed colour of its own (the same in every figure, from its name).  Agg backend: files only, no display.
"""

from __future__ import annotations

import math
import zlib
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # before pyplot: never open a window, work without a display
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

FOLLOWER_LABELS = {"backstepping": "Backstepping", "feedback-linearisation": "Feedback Linearisation",
                   "nlgl": "3D-NLGL", "carrot": "3D Carrot-Chasing", "plos": "PLOS", "vector-field": "Vector field",
                   "mpc": "Linear MPC"}
FOLLOWER_COLOURS = {"backstepping": "tab:red", "feedback-linearisation": "tab:blue", "nlgl": "tab:purple",
                    "carrot": "tab:green"}
OTHER_COLOURS = ("tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "goldenrod", "teal", "slategrey")
PATH_COLOUR = "0.35"
DPI = 130
LOG_SCALE_DECADES = 2.0  # a panel whose positive values span more than this many decades goes log


def label(follower: str) -> str:
    return FOLLOWER_LABELS.get(follower, follower)


def colour(follower: str) -> str:
    """The paper's colour for its four followers; any other follower a fixed colour of its own."""
    if follower in FOLLOWER_COLOURS:
        return FOLLOWER_COLOURS[follower]
    return OTHER_COLOURS[zlib.crc32(follower.encode()) % len(OTHER_COLOURS)]


def save(fig, out: Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return out


def values(items, key: str) -> np.ndarray:
    """``key`` of each dict (None or missing -> NaN)."""
    out = []
    for item in items:
        v = item.get(key) if item else None
        out.append(float(v) if isinstance(v, (int, float)) and v is not None else math.nan)
    return np.array(out)


def auto_log(ax, data: np.ndarray) -> None:
    """Log scale on ``ax`` when ``data``'s positive values span more than LOG_SCALE_DECADES."""
    positive = data[np.isfinite(data) & (data > 0)]
    if len(positive) >= 2 and math.log10(positive.max() / positive.min()) > LOG_SCALE_DECADES:
        ax.set_yscale("log")
