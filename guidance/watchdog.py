"""A wall-clock watchdog around the follower's calls: a follower that never returns must not leave the
vehicle without a word.

``watch(what)`` marks a call as running; a daemon thread checks every ``poll_s`` and, once a call has
run longer than ``timeout_s`` (wall time: a hang is a property of the machine, not of the flight), calls
``on_hang(what, seconds)`` once, from the watchdog thread.  The main thread is stuck inside the
follower at that moment, so ``on_hang`` owns the process from then on (guidance.__main__: say why,
leave lockstep, let the autopilot's failsafe land the vehicle, write the record, exit non-zero).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from contextlib import contextmanager

log = logging.getLogger(__name__)


class CallHung(RuntimeError):
    """A watched call came back after the watchdog had already given up on it."""


class CallWatchdog:
    def __init__(self, timeout_s: float, on_hang: Callable[[str, float], None], poll_s: float = 0.05,
                 block_late_return: bool = True):
        """``block_late_return``: a call that returns after the watchdog fired blocks forever (the
        guidance process, which ``on_hang`` ends); else it raises ``CallHung`` (a caller in someone
        else's process, such as ``LockstepClient``, must get control back)."""
        self.timeout_s = float(timeout_s)
        self.block_late_return = block_late_return
        self.on_hang = on_hang
        self.poll_s = poll_s
        self.fired = threading.Event()
        self._call: tuple[str, float] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="follower-watchdog", daemon=True)
        self._thread.start()

    @contextmanager
    def watch(self, what: str):
        self._call = (what, time.perf_counter())
        try:
            yield
        finally:
            self._call = None
            if self.fired.is_set():  # too late: the watchdog has taken over; never answer again
                if self.block_late_return:
                    self._stop.wait()
                else:
                    raise CallHung(f"{what} did not return within {self.timeout_s:g} s")

    def _run(self) -> None:
        while not self._stop.wait(self.poll_s):
            call = self._call
            if call is None:
                continue
            what, started = call
            elapsed = time.perf_counter() - started
            if elapsed > self.timeout_s:
                self.fired.set()
                log.error("%s has not returned for %.1f s (watchdog %.1f s)", what, elapsed, self.timeout_s)
                self.on_hang(what, elapsed)
                return

    def close(self) -> None:
        self._stop.set()
