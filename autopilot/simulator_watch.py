"""Is the simulator still there?  Watched on the wall clock, since simulated time comes from it.

The simulator's HIL_SENSOR is the autopilot's clock (PX4's lockstep).  When it stops:

- **real time** (the simulator paces itself to the wall clock): after ``QP_SIM_LOSS_T`` wall seconds
  without one the sensors are *lost*: SYS_STATUS clears their health bits, HEARTBEAT says
  MAV_STATE_CRITICAL, "Simulator lost" is told once and arming is refused, until sensors come back
  ("Simulator regained").  The links stay alive on wall time meanwhile (the flight controller's
  wall-clock heartbeat).
- **lockstep** (the simulator steps when the autopilot answers): simulated time stands still, as in
  PX4 SITL, so nothing can time out and no failsafe fires; the autopilot says once that it is
  waiting, and goes on answering heartbeats and commands on wall time.

Silence is counted from the later of the last HIL_SENSOR and the last control tick: while the
autopilot itself waits (for its lockstep client) the simulator is waiting for it, not gone.  A
HIL_SENSOR held back (time held at 0 for a lockstep client) is not silence either.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from quadpath_interfaces.mavlink import mavlink

log = logging.getLogger(__name__)
M = mavlink


class SimulatorWatch:
    def __init__(self, params, notify: Callable[[int, str], None], realtime: bool):
        self.params = params
        self.notify = notify
        self.realtime = realtime
        self.lost = False  # real time: no sensors for QP_SIM_LOSS_T
        self.waiting = False  # lockstep: simulated time stands still
        self._heard_wall: float | None = None  # None until the first HIL_SENSOR

    @property
    def sensors_ok(self) -> bool:
        return not self.lost

    def heard(self, wall: float) -> None:
        """A HIL_SENSOR arrived."""
        self._heard_wall = wall
        if self.lost:
            self.lost = False
            self.notify(M.MAV_SEVERITY_INFO, "Simulator regained")
        elif self.waiting:
            self.waiting = False
            log.info("the simulator steps again")

    def poll(self, wall: float, holding_sensor: bool, last_tick_wall: float) -> bool:
        """Look at the silence; True when the simulator has just been declared lost (real time)."""
        if self._heard_wall is None or holding_sensor or self.lost or self.waiting:
            return False
        if wall - max(self._heard_wall, last_tick_wall) < self.params["QP_SIM_LOSS_T"]:
            return False
        if self.realtime:
            self.lost = True
            self.notify(M.MAV_SEVERITY_CRITICAL, "Simulator lost")
            return True
        self.waiting = True
        self.notify(M.MAV_SEVERITY_WARNING, "Waiting for the simulator (lockstep)")
        return False
