"""Progress of a long command: one status line that rewrites itself on a terminal, nothing elsewhere.

``fly``, ``experiment`` and ``plot`` share it.  On a terminal (stderr is a TTY) ``update`` redraws a
single line — simulated time, runs done, what is left — at most every ``min_interval_s``; when stderr
is a file or a pipe (CI, a test's capture) ``update`` writes nothing, so logs hold results, not
redraws.  ``note`` is for the lines a command always printed (one per finished run): they go out
whatever the stream, above the status line, which is then drawn again.
"""

from __future__ import annotations

import math
import shutil
import sys
import time

CLEAR_LINE = "\r\x1b[K"  # back to column 0, erase to the end of the line (VT100, every terminal since)
MIN_INTERVAL_S = 0.2  # a redraw at most this often: faster is flicker, not information


def is_terminal(stream) -> bool:
    """Whether ``stream`` is a terminal a person watches (False for files, pipes, closed streams)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or already closed
        return False


def clock(seconds: float) -> str:
    """``m:ss`` (``h:mm:ss`` from an hour) of a duration in s."""
    s = max(0, int(round(seconds)))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


def time_left(done: float, total: float, elapsed_s: float) -> float | None:
    """Wall s still to go at the rate so far (``done`` of ``total`` in ``elapsed_s``); None before
    anything is done."""
    if not done > 0 or not total > 0 or not math.isfinite(elapsed_s):
        return None
    return max(0.0, elapsed_s * (total - done) / done)


def count_line(what: str, done: int, total: int, elapsed_s: float, unit: str = "runs") -> str:
    """``steady: 3/24 runs · 1:20 elapsed · ~9:40 left`` — an experiment's or a plot's status line."""
    left = time_left(done, total, elapsed_s)
    tail = f" · ~{clock(left)} left" if left is not None and done < total else ""
    return f"{what}: {done}/{total} {unit} · {clock(elapsed_s)} elapsed{tail}"


class Rate:
    """Time left from the rate since the first reading (a flight's γ, whose start is not zero work)."""

    def __init__(self, clock=time.monotonic):
        self._clock = clock
        self._first: tuple[float, float] | None = None

    def left(self, done: float, total: float) -> float | None:
        now = self._clock()
        if self._first is None:
            self._first = (now, done)
            return None
        t0, done0 = self._first
        return time_left(done - done0, total - done0, now - t0)


class Progress:
    """A status line on ``stream`` (default stderr) when it is a terminal; silent otherwise.

    ``enabled`` overrides the terminal test (tests, a ``--progress`` flag); ``clock`` is the wall clock
    the redraws are rationed by."""

    def __init__(self, stream=None, enabled: bool | None = None, min_interval_s: float = MIN_INTERVAL_S,
                 clock=time.monotonic):
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = is_terminal(self.stream) if enabled is None else bool(enabled)
        self.min_interval_s = min_interval_s
        self._clock = clock
        self._last_draw = -math.inf
        self._shown = ""  # the status line on screen now ("" = none)
        self.started = clock()

    @property
    def elapsed_s(self) -> float:
        return self._clock() - self.started

    def update(self, text: str, force: bool = False) -> None:
        """Redraw the status line (rationed to one per ``min_interval_s`` unless ``force``)."""
        if not self.enabled:
            return
        now = self._clock()
        if not force and now - self._last_draw < self.min_interval_s:
            return
        self._last_draw = now
        self._shown = self._fit(text)
        self.stream.write(CLEAR_LINE + self._shown)
        self.stream.flush()

    def note(self, text: str) -> None:
        """A permanent line, on every stream; on a terminal above the status line, which stays."""
        if self._shown:
            self.stream.write(CLEAR_LINE)
        self.stream.write(text + "\n")
        if self._shown:
            self.stream.write(self._shown)
        self.stream.flush()

    def close(self) -> None:
        """Erase the status line (the terminal is left as it was before)."""
        if self._shown:
            self.stream.write(CLEAR_LINE)
            self.stream.flush()
            self._shown = ""

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _fit(self, text: str) -> str:
        """One terminal row: a longer line would wrap, and \\r would then redraw only its last row."""
        width = shutil.get_terminal_size((100, 24)).columns - 1
        return text if len(text) <= width else text[:max(1, width - 1)] + "…"
