"""Your own guidance code in quadpath's lockstep loop, from your own Python process.

    from guidance.api import LockstepClient, VelocityAltitudeYaw, build_path

    def step(state):                       # called at rate_hz of simulated time
        return VelocityAltitudeYaw(0.5, 0.0, 3.0, 1.57)

    with LockstepClient("udpin://127.0.0.1:14540") as client:   # where the stack's API link sends
        record = client.fly(step, build_path("line"), laps=1)

It flies exactly what the built-in guidance flies — MIS_TAKEOFF_ALT, arm, take off to the path start,
OFFBOARD, the laps, land, disarm — with your function (or any ``Follower``) in the follow phase, and
answers every sample in lockstep (MAV_CMD_USER_1 registration, setpoints stamped with the sample's time:
README, *Lockstep offboard clients*), so the same stack, path and seed give the same flight on any
machine.  Faults in your code end the flight as they do for a plugin (guidance.flight_plan): the
record says why and the autopilot's failsafe lands the vehicle.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable

from guidance.flight_plan import START_GROUND, PathFlight, Phase, Tolerances, flight_record
from guidance.followers.base import Follower, FollowerOutput, FollowerStatus
from guidance.offboard import LinkLost, OffboardLink
from guidance.paths.base import Path
from guidance.registry import build_path
from guidance.watchdog import CallWatchdog
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, Airframe, load_airframe
from quadpath_interfaces.flight_record import FlightRecord
from quadpath_interfaces.records import VehicleState
from quadpath_interfaces.signing import SigningKey, load_key_file

log = logging.getLogger(__name__)


class StepFollower(Follower):
    """A ``step(state) -> setpoint`` function as a follower; its progress γ is the path's forward-only
    closest point to the vehicle (``Path.progress``), so laps count as for any follower."""

    name = "step"
    output = FollowerOutput.VELOCITY_ALTITUDE_YAW

    def __init__(self, path: Path, step: Callable[[VehicleState], object], output: FollowerOutput,
                 rate_hz: float, name: str):
        super().__init__(path, {"rate_hz": rate_hz})
        self.name = name
        self.output = output
        self.step = step
        self._gamma = path.gamma_start
        self._distance: float | None = None

    def reset(self, state: VehicleState) -> None:
        self._gamma = self.path.gamma_start

    def update(self, state: VehicleState):
        c = self.path.progress(state.position, self._gamma)
        self._gamma, self._distance = c.gamma, c.distance
        return self.step(state)

    @property
    def gamma(self) -> float:
        return self._gamma

    def status(self) -> FollowerStatus:
        return FollowerStatus(self._gamma, self._distance)


def parse_connection(connection: str) -> int:
    """'udpin://127.0.0.1:14540' (MAVSDK's form) or 'udpin:127.0.0.1:14540' (pymavlink's) -> the port."""
    text = connection.strip()
    for prefix in ("udpin://", "udpin:"):
        if text.startswith(prefix):
            host, _, port = text[len(prefix):].rpartition(":")
            if host not in ("127.0.0.1", "localhost", ""):
                raise ValueError(f"quadpath listens on 127.0.0.1 only, not {host!r}")
            try:
                return int(port)
            except ValueError:
                break
    raise ValueError(f"expected udpin://127.0.0.1:PORT, not {connection!r}")


class LockstepClient:
    def __init__(self, connection: str = "udpin://127.0.0.1:14540", system_id: int = 1,
                 airframe: Airframe | str | None = None, connect_timeout_s: float = 30.0,
                 sample_timeout_s: float = 10.0, follower_timeout_s: float = 5.0,
                 signing_key: SigningKey | str | os.PathLike | None = None):
        """``signing_key``: a SigningKey or a key file, for a stack started with ``--signing-key``."""
        self.airframe = airframe if isinstance(airframe, Airframe) else load_airframe(airframe or DEFAULT_AIRFRAME)
        if signing_key is not None and not isinstance(signing_key, SigningKey):
            signing_key = load_key_file(signing_key)
        self.link = OffboardLink(parse_connection(connection), None, system_id, airframe=self.airframe,
                                 signing_key=signing_key)
        self.connect_timeout_s = connect_timeout_s
        self.sample_timeout_s = sample_timeout_s
        self.follower_timeout_s = follower_timeout_s
        self._connected = False

    def __enter__(self) -> LockstepClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self.link.close()

    def fly(self, step: Callable[[VehicleState], object] | Follower, path: Path | str, laps: float = 1.0, *,
            output: FollowerOutput = FollowerOutput.VELOCITY_ALTITUDE_YAW, rate_hz: float = 50.0,
            max_sim_time_s: float = 600.0, tolerances: Tolerances | None = None,
            start: str = START_GROUND) -> FlightRecord:
        """Take off, fly ``laps`` laps of ``path`` with ``step`` (or a Follower built on the course), land.

        ``path``: a Path (the course is ``path.for_laps(laps)``) or a registered name.  A Follower
        given here must already be built on that course.  ``tolerances``: how still the vehicle must
        hold at the path's start before ``step`` takes over, and the phases' time limits; the defaults
        (5 cm, 5 cm/s) suit ground truth in calm air.  A stack on its EKF or in a mean wind never holds
        that still: pass the fixture's ``stack.tolerances`` (what ``quadpath fly`` uses there).
        ``start="hover"``: the vehicle hovers at the path's start already (the fixture's
        ``airborne=True``): arm it there and follow at once, without the take-off."""
        course = (build_path(path) if isinstance(path, str) else path).for_laps(laps)
        if isinstance(step, Follower):
            follower = step
            if follower.path.spec() != course.spec():
                raise ValueError("the follower must be built on path.for_laps(laps)")
        else:
            follower = StepFollower(course, step, output, rate_hz, getattr(step, "__name__", "step"))
        link = self.link
        if not self._connected:
            link.connect(self.connect_timeout_s)
            self._connected = True
        interval_us = int(round(1e6 / follower.rate_hz))
        link.configure_streams(interval_us)
        link.register_lockstep(interval_us)
        # A call that hangs: the autopilot drops a silent client after its lockstep timeout and fails
        # safe; when the call comes back it raises, and the flight ends as for any fault.
        watchdog = CallWatchdog(self.follower_timeout_s, lambda what, s: None, block_late_return=False)
        flight = PathFlight(link, follower, laps, tolerances, watchdog=watchdog, start=start)
        try:
            while not flight.finished:
                state = link.next_sample(self.sample_timeout_s)
                if state.t > max_sim_time_s:
                    flight.fail(state.t, f"simulated time limit {max_sim_time_s} s")
                    link.leave_lockstep(state, [], flight.start)
                    break
                link.reply(state, *flight.within_time_limit(state, flight.step(state), interval_us * 1e-6,
                                                            max_sim_time_s))
        except LinkLost:
            if flight.phase != Phase.FAILSAFE:
                raise
            log.warning("the link went quiet while the failsafe was landing")
        finally:
            watchdog.close()
        return flight_record(flight, follower.name, course.spec().name, follower.rate_hz, True)
