"""When the simulator may take its next HIL step on the wall clock, at a factor × real time.

Two uses, one difference:

* **real time** (``sitl --realtime --speed F``): each step has its wall moment, origin + t / F, and a
  step taken late (a busy machine, a slow autopilot) is made up for: the steps after it are due at
  once until the schedule is met again, so simulated and wall time stay aligned;
* **a lockstep ceiling** (``sitl --max-speed F``): the steps still wait for the autopilot's answers,
  and besides never run faster than F × real time, as Gazebo's real-time factor paces PX4's lockstep.
  A stall is not made up for: once a step is more than a step's wall period late the schedule starts
  again from it, so no burst of quick steps follows a slow one.

Pacing only delays steps: what a step computes does not depend on it, so a paced lockstep flight is
the same flight as an unpaced one, to the bit.
"""

from __future__ import annotations

import time
from collections.abc import Callable


class Pacer:
    def __init__(self, factor: float, period_s: float, catch_up: bool,
                 clock: Callable[[], float] = time.perf_counter):
        if not factor > 0:
            raise ValueError(f"a pace is a positive factor of real time, not {factor!r}")
        self.factor = factor
        self.catch_up = catch_up
        self.clock = clock
        self._late_s = period_s / factor  # a ceiling's slack: one step's wall period
        self._origin_wall = clock()
        self._origin_sim = 0.0

    def restart(self, sim_t: float) -> None:
        """The schedule starts again now at ``sim_t`` (the first step, a resume after a pause)."""
        self._origin_wall, self._origin_sim = self.clock(), sim_t

    def delay(self, sim_t: float) -> float:
        """Wall seconds to wait before the step at ``sim_t`` (zero or less: it is due)."""
        return self._origin_wall + (sim_t - self._origin_sim) / self.factor - self.clock()

    def taking(self, sim_t: float) -> None:
        """The step at ``sim_t`` is taken now: a ceiling lets a stall go rather than catch it up."""
        if not self.catch_up and -self.delay(sim_t) > self._late_s:
            self.restart(sim_t)
