"""How much of an estimation error reaches the vehicle: the closed loop's frequency response from a
position error in what the controllers see to where the vehicle truly flies.

A real vehicle's controllers fly on an estimate, and its error is not white: PX4's GPS model is a
Gauss-Markov error with τ ≈ 2.4 s, most of its power below 1 rad/s.  A follower-and-autopilot loop
passes low frequencies 1:1 (the vehicle follows its estimate wherever it goes), filters high ones,
and a lightly damped mode in between amplifies whatever noise falls on it.  This measures that
transfer, one frequency at a time, in one process on the stack's own code: sitl's plant
(``sitl.simulation``), the autopilot's Table 3 cascade or thrust-torque allocation, the follower, at
the stack's rates (physics 1 kHz, control 250 Hz, the follower at its own rate), ground truth for
every state except the position, to which a radial sinusoid b(t) = a sin ωt is added.  The response
is the least-squares fit of the truth's radial offset from the path's radius at ω, relative to a:
|T| = 1 means the vehicle moves exactly with the error, |T| > 1 that the loop amplifies it.

Only for paths about the world z axis with a constant radius (the helix, the circle): "radial" is
then well defined and the path's own tracking error is a constant the fit takes out.  No MAVLink,
no processes: the link's latency is not in it (a one-tick guidance delay adds phase, so the real
chain's peak can only be higher).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from autopilot.cascade import CascadeTarget, Horizontal, Table3Cascade
from autopilot.estimator import make_estimate
from autopilot.mixer import ThrustTorqueAllocator
from autopilot.params import ParamStore, flight_params, load_gains
from guidance.registry import build_path, follower_class, make_follower
from quadpath_interfaces.airframe import load_airframe
from quadpath_interfaces.frames import euler_to_quaternion
from quadpath_interfaces.records import PositionYaw, ThrustTorque, VelocityAltitudeYaw
from sitl.simulation import InitialState, Simulation
from sitl.wind import make_wind

CONTROL_RATE_HZ = 250.0  # the autopilot's tick = the HIL step (DESIGN §4)
HOVER_S = 5.0  # at the path start before the follower takes over (the stack settles there too)
HANDOVER_SETTLE_S = 10.0  # the follower's own capture transient, before the injection starts
#: from the injection's start to the fit: a lightly damped mode takes its time to reach its steady
#: amplitude (NLGL on the helix at 1.1 rad/s: |T| 10.0 after 15 s, 12.4 after 30 s, 13.2 after 45 s)
INJECTION_SETTLE_S = 45.0
MIN_PERIODS = 4  # fitted, at least; and at least MIN_FIT_S of simulated time
MIN_FIT_S = 40.0
DEFAULT_AMPLITUDE_M = 0.02  # the size of px4-sitl's GPS error (2.6 cm 1σ horizontally)
DEFAULT_OMEGAS = (0.2, 0.5, 0.8, 1.1, 1.5, 2.5)  # rad/s


@dataclass(frozen=True)
class ResponsePoint:
    omega: float  # rad/s
    gain: float  # |T|: the truth's radial response over the injected amplitude
    phase_deg: float  # of the truth's response against the injected error (180°: moves against it)
    offset_m: float  # the radial mean over the fit: the follower's own steady error on this path


def fit_sinusoid(t: np.ndarray, y: np.ndarray, omega: float) -> tuple[float, float, float]:
    """(amplitude, phase in rad, mean) of the least-squares y ≈ A sin(ωt + φ) + c."""
    basis = np.column_stack([np.sin(omega * t), np.cos(omega * t), np.ones_like(t)])
    (s, c, mean), *_ = np.linalg.lstsq(basis, y, rcond=None)
    return math.hypot(s, c), math.atan2(c, s), mean


class LoopResponse:
    """One follower on one path, on the plant and the autopilot's control law; ``params`` are the
    autopilot's (QP_* names, e.g. {"QP_YAW_KD": 5.0}), ``follower_params`` the follower's."""

    def __init__(self, follower: str, path: str = "helix", follower_params: dict | None = None,
                 params: dict | None = None, airframe: str | None = None,
                 injection_settle_s: float = INJECTION_SETTLE_S, min_fit_s: float = MIN_FIT_S):
        self.injection_settle_s = float(injection_settle_s)
        self.min_fit_s = float(min_fit_s)
        self.airframe = load_airframe(airframe) if airframe else load_airframe()
        self.path = build_path(path)
        if not self.path.periodic:
            raise ValueError(f"{path}: an open path; the response needs one flown round and round (helix, circle)")
        self.follower_ref = follower
        self.follower_params = dict(follower_params or {})
        self.resolved = follower_class(follower).resolve_params(self.follower_params)  # refuse bad ones now
        self.params = ParamStore(load_gains() + flight_params(self.airframe.hover_percent, 1))
        for name, value in (params or {}).items():
            ok, why = self.params.set(name, float(value))
            if not ok:
                raise ValueError(f"{name}: {why}")
        x0, y0, _ = self.path.point(self.path.gamma_start)
        self.radius = math.hypot(x0, y0)
        if self.radius < 1e-6:
            raise ValueError(f"{path}: its start is on the z axis; a radial error needs a radius")

    def measure(self, omega: float, amplitude_m: float = DEFAULT_AMPLITUDE_M) -> ResponsePoint:
        """Fly, inject a sin(ωt) radially from HANDOVER_SETTLE_S after the hand-over, fit the
        truth's response from ``injection_settle_s`` later over at least MIN_PERIODS periods."""
        af = self.airframe
        fit_s = max(self.min_fit_s, MIN_PERIODS * 2.0 * math.pi / omega)
        t_inject = HOVER_S + HANDOVER_SETTLE_S
        t_fit = t_inject + self.injection_settle_s
        t_end = t_fit + fit_s
        path = self.path.for_laps(self._laps_for(t_end - HOVER_S))
        follower = make_follower(self.follower_ref, path, self.follower_params, af)
        cascade = Table3Cascade(self.params, af)
        allocator = ThrustTorqueAllocator(af)
        sim = Simulation(af, make_wind("none"), hil_period_us=round(1e6 / CONTROL_RATE_HZ))
        x0, y0, z0 = path.point(path.gamma_start)
        tx, ty, _ = path.tangent(path.gamma_start)
        psi0 = math.atan2(ty, tx)  # facing along the path, as the stack hands over
        sim.place(InitialState(x0, -y0, -z0, -psi0, True, None))
        dt = 1.0 / CONTROL_RATE_HZ
        follower_every = max(1, round(CONTROL_RATE_HZ / follower.params["rate_hz"]))
        hold = CascadeTarget(Horizontal.POSITION, x0, y0, z0, psi0)
        setpoint = None
        times, radial = [], []
        step = 0
        while sim.t < t_end:
            t = sim.t
            obs = sim.observe()
            q = euler_to_quaternion(*obs.euler_ned)
            truth = make_estimate(t, obs.position_ned, obs.velocity_frd, obs.rates_frd, q, obs.specific_force_frd,
                                  af.gravity)
            s = truth.state
            r_true = math.hypot(s.x, s.y)
            if t >= t_inject:
                bias = amplitude_m * math.sin(omega * (t - t_inject))
                seen = truth._replace(state=s._replace(x=s.x * (1.0 + bias / r_true), y=s.y * (1.0 + bias / r_true)))
                if t >= t_fit:
                    times.append(t - t_inject)
                    radial.append(r_true - self.radius)
            else:
                seen = truth
            if t >= HOVER_S:
                if setpoint is None:
                    follower.reset(seen.state)
                if step % follower_every == 0 or setpoint is None:
                    setpoint = follower.update(seen.state)
            sim.apply_actuators([m / 100.0 for m in self._motors(setpoint, hold, seen, cascade, allocator, dt)], True)
            sim.advance()
            step += 1
        gain, phase, offset = fit_sinusoid(np.array(times), np.array(radial), omega)
        return ResponsePoint(omega, gain / amplitude_m, math.degrees(phase), offset)

    def _laps_for(self, duration_s: float) -> float:
        """Laps enough for ``duration_s`` of following: at up to twice the follower's V_path."""
        speed = 2.0 * float(self.resolved.get("v_path_mps", 1.0))
        g0 = self.path.gamma_start
        lap = self.path.points(np.linspace(g0, g0 + self.path.lap_gamma, 721))
        lap_m = float(np.sum(np.linalg.norm(np.diff(lap, axis=0), axis=1)))
        return math.ceil(duration_s * speed / lap_m) + 1.0

    @staticmethod
    def _motors(setpoint, hold, seen, cascade, allocator, dt) -> list[float]:
        """Motor % for a follower's setpoint the way the autopilot's commander routes each kind."""
        if setpoint is None:
            return cascade.update(seen, hold, dt)
        if isinstance(setpoint, ThrustTorque):
            return allocator.percent(*setpoint)
        if isinstance(setpoint, VelocityAltitudeYaw):
            target = CascadeTarget(Horizontal.VELOCITY_BODY, setpoint.u, setpoint.v, setpoint.z, setpoint.yaw)
        elif isinstance(setpoint, PositionYaw):
            target = CascadeTarget(Horizontal.POSITION, setpoint.x, setpoint.y, setpoint.z, setpoint.yaw)
        else:
            raise TypeError(f"a follower's setpoint must be a record of quadpath_interfaces.records, not {setpoint!r}")
        return cascade.update(seen, target, dt)


def sweep(follower: str, omegas=DEFAULT_OMEGAS, amplitude_m: float = DEFAULT_AMPLITUDE_M, path: str = "helix",
          params: dict | None = None, follower_params: dict | None = None, progress=None,
          injection_settle_s: float = INJECTION_SETTLE_S) -> list[ResponsePoint]:
    loop = LoopResponse(follower, path, follower_params, params, injection_settle_s=injection_settle_s)
    points = []
    for omega in omegas:
        points.append(loop.measure(float(omega), amplitude_m))
        if progress is not None:
            progress(follower, points[-1])
    return points


def format_table(results: dict[str, list[ResponsePoint]]) -> str:
    """ω down the side, one |T| (phase) column per follower."""
    followers = list(results)
    omegas = [p.omega for p in results[followers[0]]]
    lines = ["ω rad/s  " + "".join(f"{f:>24}" for f in followers)]
    for i, omega in enumerate(omegas):
        cells = "".join(f"{results[f][i].gain:>13.2f}× ({results[f][i].phase_deg:+5.0f}°)" for f in followers)
        lines.append(f"{omega:7.2f}  {cells}")
    peak = "".join(f"{max(results[f], key=lambda p: p.gain).omega:>17.2f} rad/s " for f in followers)
    lines.append(f"peak at {peak}")
    return "\n".join(lines)


def parse_assignments(items: list[str] | None) -> dict[str, float]:
    """["QP_YAW_KD=5", ...] -> {"QP_YAW_KD": 5.0}."""
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep:
            raise ValueError(f"expected NAME=VALUE, not {item!r}")
        out[name.strip()] = float(value)
    return out


def run(args) -> int:
    """``quadpath response``: the table, and ``--json`` with every point."""
    import json

    from tools.progress import Progress, count_line

    try:
        params = parse_assignments(args.param)
        for follower in args.followers:
            LoopResponse(follower, args.path, params=params)  # a bad name or parameter fails before any flying
    except ValueError as exc:
        print(f"quadpath response: error: {exc}", file=sys.stderr)
        return 2
    total = len(args.followers) * len(args.omega)
    results: dict[str, list[ResponsePoint]] = {}
    with Progress() as progress:
        for follower in args.followers:
            results[follower] = sweep(
                follower, args.omega, args.amplitude, args.path, params,
                progress=lambda f, p: progress.update(count_line(f"{f} ω {p.omega:g}: |T| {p.gain:.2f}",
                                                                 sum(len(v) for v in results.values()) + 1,
                                                                 total, progress.elapsed_s, "points")))
    gains = ", ".join(f"{k}={v:g}" for k, v in params.items()) or "Table 3 gains"
    print(f"quadpath response: a {args.amplitude * 100:g} cm radial sinusoid in the position the controllers see, "
          f"the truth's radial response on the {args.path} ({gains})")
    print(format_table(results))
    if args.json:
        doc = {"path": args.path, "amplitude_m": args.amplitude, "params": params,
               "followers": {f: [{**p.__dict__, "offset_m": float(p.offset_m)} for p in points]
                             for f, points in results.items()}}
        args.json.write_text(json.dumps(doc, indent=2))
    return 0
