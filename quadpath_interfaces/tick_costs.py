"""Where a lockstep process spends its wall time, per simulated tick: cheap counters, always on.

Each program marks the end of every activity of its loop; the time since the previous mark is
charged to the activity named.  The marks cover the whole loop, so the shares add up to the wall
time, and one mark costs one ``perf_counter`` call and one addition.  ``quadpath bench`` reads the
``summary()`` each program writes at exit and prints µs per HIL tick.
"""

from __future__ import annotations

import time


class TickCosts:
    def __init__(self, activities: tuple[str, ...]):
        self.activities = activities
        self.totals = dict.fromkeys(activities, 0.0)
        self.ticks = 0
        self._last = time.perf_counter()

    def restart(self) -> None:
        """Start counting from now (what came before, e.g. waiting for a partner, is not charged)."""
        self.totals = dict.fromkeys(self.activities, 0.0)
        self.ticks = 0
        self._last = time.perf_counter()

    def mark(self, activity: str) -> None:
        """Charge the time since the previous mark to ``activity``."""
        now = time.perf_counter()
        self.totals[activity] += now - self._last
        self._last = now

    def tick(self) -> None:
        self.ticks += 1

    def summary(self) -> dict:
        """{"ticks": n, "wall_s": total, "total_s": {activity: s}, "us_per_tick": {activity: µs}}."""
        wall = sum(self.totals.values())
        per = {a: (v / self.ticks * 1e6 if self.ticks else None) for a, v in self.totals.items()}
        return {"ticks": self.ticks, "wall_s": wall, "total_s": dict(self.totals), "us_per_tick": per}
