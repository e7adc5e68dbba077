"""The figures of one flight (``quadpath plot RUN_DIR``), from its run folder alone.

A run folder is what ``quadpath fly --out DIR`` leaves (truth.bin, guidance.json, metrics.json,
config.json, estimate.bin when the EKF flew) or one run of an experiment (``DIR/<campaign>/runs/<run>/``:
guidance.json, spec.json, and truth.bin with ``--keep-truth``).  Distance, yaw error and laps are
tools.metrics.Track's — the metrics' own computation, not a second one.  Positions are in the paper's
frame (x north, y west, z up); the logged vectors (wind) in NED, as logged.

One function per figure, each writing one PNG and returning its path (None when the run has nothing
for it): ``plot_run`` draws every figure of a run, ``plot_folder`` every run under a folder.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from guidance.registry import build_course
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, Airframe, load_airframe
from quadpath_interfaces.estimate_log import read_estimate_log
from quadpath_interfaces.flight_record import FlightRecord
from quadpath_interfaces.frames import flip, wrap_pi
from quadpath_interfaces.truth import AIR_VELOCITY_COLUMNS, TruthLog
from tools.metrics import Track, read_json
from tools.plots.style import PATH_COLOUR, colour, label, save

TRUTH, RECORD, METRICS, ESTIMATE = "truth.bin", "guidance.json", "metrics.json", "estimate.bin"
PLOTS = "plots"  # RUN_DIR/plots: the default --out
#: the follower output that bypasses the autopilot's cascade (guidance.followers.base.FollowerOutput)
THRUST_TORQUE_OUTPUT = "thrust-torque"
CONTROL_ORIENTED = ("backstepping", "feedback-linearisation")  # survey Algorithms 1-2, whatever their record says
MAX_LINE_POINTS = 4000  # a time series is drawn as at most this many points (about 3 per pixel column)
MAX_3D_SEGMENTS = 4000  # the coloured 3D track is thinned to this many segments: an hour's log stays quick
WHOLE_LAP_SHORTFALL = 1e-3  # a lap short of a whole lap_gamma by less than this fraction is whole (the metrics')
LAP_SHADES = ("0.90", "0.97")  # alternating lap bands
BULK_PERCENTILE = 1.0  # the torque panels' y range: the 1st-99th percentile of the following, padded
AXIS_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")


class RunFolderError(ValueError):
    """Not a run folder, or one without what the figures need (said in one line)."""


@dataclass
class Run:
    """A run folder read back: the truth log, the flight record, the metrics if any, and the
    follower's track against its path (None if it never took over)."""

    folder: Path
    truth: TruthLog
    record: FlightRecord
    metrics: dict
    track: Track | None = None
    laps: list[dict] = field(default_factory=list)  # tools.metrics.Track.laps: one entry per lap flown
    lap_times: list[tuple[float, float]] = field(default_factory=list)
    estimate: dict | None = None

    @property
    def follower(self) -> str:
        return self.record.follower

    @property
    def title(self) -> str:
        return f"{label(self.follower)} on the {self.record.path_spec.name}"

    @property
    def control_oriented(self) -> bool:
        """Thrust and torques are the follower's output: its record says so, or it is Algorithm 1 or 2."""
        return self.record.follower_output == THRUST_TORQUE_OUTPUT or self.follower in CONTROL_ORIENTED

    def airframe(self) -> Airframe:
        return load_airframe(self.truth.header.get("airframe") or DEFAULT_AIRFRAME)

    def events(self) -> dict[str, float]:
        return dict(self.record.events)


def is_run_folder(folder: Path) -> bool:
    return (folder / RECORD).is_file()


def load_run(folder: str | Path, progress=None) -> Run:
    """The run folder read back; ``progress(text)`` hears how far the track is on a long log."""
    folder = Path(folder)
    if not is_run_folder(folder):
        raise RunFolderError(f"{folder}: not a run folder (no {RECORD})")
    if not (folder / TRUTH).is_file():
        raise RunFolderError(f"{folder}: no {TRUTH} (an experiment keeps its runs' truth logs with --keep-truth)")
    truth = TruthLog.read(folder / TRUTH)
    record = FlightRecord.read(folder / RECORD)
    if len(truth) < 2:
        raise RunFolderError(f"{folder}: the truth log holds {len(truth)} row(s)")
    run = Run(folder, truth, record, read_json(folder / METRICS))
    if record.follow_started is not None:
        # the metrics' own interval: from the hand-over to the landing (a campaign run: its duration)
        end = record.events.get("land")
        if end is None and record.duration_s:
            end = record.follow_started + record.duration_s
        tell = None if progress is None else (lambda fraction: progress(f"the track against the path {fraction:.0%}"))
        track = Track(truth, build_course(record.path_spec), record.follow_started, end, tell)
        if len(track) >= 2:
            run.track = track
            laps = record.laps or (track.gamma[-1] - track.path.gamma_start) / record.lap_gamma
            run.laps = track.laps(record.lap_gamma, laps) if laps > 0 else []
            run.lap_times = list(getattr(track, "lap_times", []))
    if (folder / ESTIMATE).is_file():
        run.estimate = read_estimate_log(folder / ESTIMATE)
    return run


# --- shared pieces ---------------------------------------------------------------------------------
def envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_LINE_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``y(t)`` thinned to about ``max_points``: each bucket of samples becomes its minimum and its
    maximum, in time order, so a peak one sample wide still shows (a stride would drop it)."""
    n = len(t)
    bucket = math.ceil(n / max(1, max_points // 2))
    if bucket <= 1:
        return t, y
    whole = n // bucket * bucket
    tb, yb = t[:whole].reshape(-1, bucket), y[:whole].reshape(-1, bucket)
    rows = np.arange(len(yb))
    lo, hi = np.argmin(yb, axis=1), np.argmax(yb, axis=1)
    first, second = np.minimum(lo, hi), np.maximum(lo, hi)
    tt = np.column_stack((tb[rows, first], tb[rows, second])).ravel()
    yy = np.column_stack((yb[rows, first], yb[rows, second])).ravel()
    return np.concatenate((tt, t[whole:])), np.concatenate((yy, y[whole:]))


def line(ax, t: np.ndarray, y: np.ndarray, **style):
    """``ax.plot`` of a time series, thinned by ``envelope`` (an hour's log draws as fast as a lap's)."""
    return ax.plot(*envelope(np.asarray(t, float), np.asarray(y, float)), **style)


def shade_laps(ax, run: Run, label_them: bool = True) -> None:
    """Alternating bands, one per lap of the metrics; each named at the foot of the axes (legends sit on top)."""
    for k, (t0, t1) in enumerate(run.lap_times):
        ax.axvspan(t0, t1, color=LAP_SHADES[k % 2], zorder=0, lw=0)
        if label_them:
            lap = run.laps[k] if k < len(run.laps) else {}
            name = f"lap {k + 1}" + ("" if is_whole(run, lap) else " (part)")
            ax.text(0.5 * (t0 + t1), 0.02, name, transform=ax.get_xaxis_transform(), ha="center",
                    va="bottom", fontsize=7, color="0.35")


def mark_events(ax, run: Run) -> None:
    """Dotted lines where the guidance took over and where it landed."""
    for name, style in (("follow", ":"), ("land", "--")):
        t = run.events().get(name)
        if t is not None:
            ax.axvline(t, color="0.45", lw=0.8, ls=style, zorder=1)


def event_legend_note(run: Run) -> str:
    """When the guidance took over and landed (the dotted and dashed lines)."""
    ev = run.events()
    parts = []
    if "follow" in ev:
        parts.append(f"dotted: follows from {ev['follow']:.1f} s")
    if "land" in ev:
        parts.append(f"dashed: lands at {ev['land']:.1f} s")
    return " · ".join(parts)


def paper_position(truth: TruthLog) -> np.ndarray:
    return np.stack(flip(truth["north"], truth["east"], truth["down"]), axis=1)


def equal_3d(ax, points: np.ndarray) -> None:
    """Equal scale on the three axes: limits on the data, the box shaped like them."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    pad = 0.05 * max(float(np.max(hi - lo)), 0.1)
    lo, hi = lo - pad, hi + pad
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect(tuple(hi - lo))


def is_whole(run: Run, lap: dict) -> bool:
    return lap.get("gamma_travelled", 0.0) >= run.record.lap_gamma * (1.0 - WHOLE_LAP_SHORTFALL)


def last_lap_text(run: Run) -> str:
    """The last whole lap's figures (a campaign's duration ends mid-lap), else the part flown."""
    if not run.laps:
        return "no lap flown"
    whole = [lap for lap in run.laps if is_whole(run, lap)]
    lap = whole[-1] if whole else run.laps[-1]
    part = "" if whole else f" (part: {lap['gamma_travelled'] / run.record.lap_gamma:.0%})"
    return (f"lap {lap['lap']}{part}: mean d {lap['mean_distance_m']:.3f} m, max {lap['max_distance_m']:.3f} m, "
            f"mean |yaw err| {lap['mean_abs_yaw_error_deg']:.2f}°")


# --- the figures -----------------------------------------------------------------------------------
def track_3d(run: Run, out: Path) -> Path:
    """The desired path dashed, the flown track coloured by its distance to the path, start and end marked."""
    fig = plt.figure(figsize=(8.0, 7.0))
    ax = fig.add_subplot(projection="3d")
    flight = paper_position(run.truth)
    ax.plot(flight[:, 0], flight[:, 1], flight[:, 2], color="0.65", lw=0.7, label="take-off, settle, landing")
    everything = [flight]
    if run.track is not None:
        path, tr = run.track.path, run.track
        g_end = max(path.gamma_end, float(tr.gamma[-1]))
        g = np.linspace(path.gamma_start, g_end, max(200, int(60 * (g_end - path.gamma_start))))
        desired = path.points(g)
        ax.plot(desired[:, 0], desired[:, 1], desired[:, 2], color=PATH_COLOUR, lw=1.2, ls="--",
                label=f"desired path ({run.record.path_spec.name})")
        everything.append(desired)
        stride = max(1, math.ceil(len(tr) / MAX_3D_SEGMENTS))
        p, d = tr.position[::stride], tr.distance[::stride]
        if len(p) >= 2:
            segments = np.stack([p[:-1], p[1:]], axis=1)
            lines = Line3DCollection(segments, cmap="viridis", lw=2.0)
            lines.set_array(0.5 * (d[:-1] + d[1:]))
            ax.add_collection(lines)
            bar = fig.colorbar(lines, ax=ax, shrink=0.6, pad=0.1)
            bar.set_label("distance to the path (m)")
        ax.plot([], [], color=colour(run.follower), lw=2.0, label=f"{label(run.follower)}, following")
        start, end = tr.position[0], tr.position[-1]
        ax.scatter(*start, s=60, color="tab:green", marker="o", depthshade=False, zorder=5,
                   label=f"hand-over, t = {tr.t[0]:.1f} s")
        ax.scatter(*end, s=60, color="tab:red", marker="s", depthshade=False, zorder=5,
                   label=f"end, t = {tr.t[-1]:.1f} s")
    equal_3d(ax, np.vstack(everything))
    ax.set_xlabel("x north (m)")
    ax.set_ylabel("y west (m)")
    ax.set_zlabel("z up (m)")
    ax.set_title(f"{run.title}: path and track\n{last_lap_text(run)}", fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    ax.view_init(elev=24, azim=-60)
    return save(fig, out)


def distance_yaw(run: Run, out: Path) -> Path | None:
    """Distance to the path and yaw error against its tangent over time, the laps shaded."""
    if run.track is None:
        return None
    tr = run.track
    fig, (ax_d, ax_y) = plt.subplots(2, 1, figsize=(9.0, 6.0), sharex=True)
    for ax in (ax_d, ax_y):
        shade_laps(ax, run, label_them=ax is ax_d)
        ax.grid(alpha=0.3)
    c = colour(run.follower)
    line(ax_d, tr.t, tr.distance, color=c, lw=1.0)
    ax_d.set_ylabel("distance to the path (m)")
    ax_d.set_ylim(bottom=0.0)
    line(ax_y, tr.t, np.degrees(tr.yaw_error), color=c, lw=1.0)
    ax_y.axhline(0.0, color="0.5", lw=0.6)
    ax_y.set_ylabel("yaw error (°)")
    ax_y.set_xlabel("simulated time (s)")
    ax_d.set_title(f"{run.title}: distance and yaw error to the path (laps shaded)\n{last_lap_text(run)}",
                   fontsize=10)
    fig.tight_layout()
    return save(fig, out)


def speed_altitude(run: Run, out: Path) -> Path:
    """Speed and altitude over the whole flight; the path's altitude at the closest point dashed."""
    t = run.truth["t"]
    fig, (ax_v, ax_z) = plt.subplots(2, 1, figsize=(9.0, 6.0), sharex=True)
    for ax in (ax_v, ax_z):
        shade_laps(ax, run, label_them=ax is ax_v)
        mark_events(ax, run)
        ax.grid(alpha=0.3)
    c = colour(run.follower)
    speed = np.linalg.norm(run.truth.columns("vn", "ve", "vd"), axis=1)
    line(ax_v, t, speed, color=c, lw=1.0, label="speed")
    v_path = run.record.params.get("v_path_mps")
    if isinstance(v_path, (int, float)):
        ax_v.axhline(v_path, color=PATH_COLOUR, lw=1.0, ls="--", label=f"v_path {v_path:g} m/s")
    ax_v.set_ylabel("speed (m/s)")
    ax_v.legend(loc="upper right", fontsize=8)
    line(ax_z, t, -run.truth["down"], color=c, lw=1.0, label="altitude")
    if run.track is not None:
        line(ax_z, run.track.t, run.track.path.points(run.track.gamma)[:, 2], color=PATH_COLOUR, lw=1.0, ls="--",
                  label="path at the closest point")
    ax_z.set_ylabel("altitude above home (m)")
    ax_z.set_xlabel("simulated time (s)")
    ax_z.legend(loc="upper left", fontsize=8)
    ax_v.set_title(f"{run.title}: speed and altitude\n{event_legend_note(run)}", fontsize=10)
    fig.tight_layout()
    return save(fig, out)


def motors(run: Run, out: Path) -> Path:
    """The four motor commands (% throttle) and speeds (rpm) of the truth log."""
    t = run.truth["t"]
    fig, (ax_c, ax_r) = plt.subplots(2, 1, figsize=(9.0, 6.0), sharex=True)
    for i in range(4):
        line(ax_c, t, run.truth[f"cmd{i + 1}"], color=AXIS_COLOURS[i], lw=0.8, label=f"motor {i + 1}")
        line(ax_r, t, run.truth[f"rpm{i + 1}"], color=AXIS_COLOURS[i], lw=0.8, label=f"motor {i + 1}")
    for ax in (ax_c, ax_r):
        shade_laps(ax, run, label_them=ax is ax_c)
        mark_events(ax, run)
        ax.grid(alpha=0.3)
    ax_c.set_ylabel("motor command (% throttle)")
    ax_r.set_ylabel("motor speed (rpm)")
    ax_r.set_xlabel("simulated time (s)")
    ax_c.legend(loc="upper right", fontsize=8, ncol=4)
    ax_c.set_title(f"{run.title}: motor commands and speeds", fontsize=10)
    fig.tight_layout()
    return save(fig, out)


def thrust_and_torques(truth: TruthLog, airframe: Airframe) -> tuple[np.ndarray, np.ndarray]:
    """(delivered, commanded): each (n, 4) of T (N), τφ, τθ, τψ (N m, paper body frame) — eq. (7) of
    the motors' logged speeds, and of the steady speeds their commands ask for (the motor map)."""
    allocation = np.array(airframe.allocation)
    rpm = truth.columns("rpm1", "rpm2", "rpm3", "rpm4")
    commands = truth.columns("cmd1", "cmd2", "cmd3", "cmd4")
    steady = np.array([[airframe.steady_rpm(float(c)) for c in row] for row in commands])
    return (rpm ** 2) @ allocation.T, (steady ** 2) @ allocation.T


def clip_to_bulk(ax, t: np.ndarray, y: np.ndarray, t_from: float | None) -> None:
    """Y limits on the bulk of ``y`` from ``t_from`` on (its 1st-99th percentiles, padded), so a
    hand-over's short peak does not flatten the rest; the clipped peak is named on the axes."""
    part = y[t >= t_from] if t_from is not None and np.any(t >= t_from) else y
    lo, hi = np.percentile(part, [BULK_PERCENTILE, 100.0 - BULK_PERCENTILE])
    pad = max(0.25 * (hi - lo), 1e-6)
    lo, hi = lo - pad, hi + pad
    if y.min() < lo or y.max() > hi:
        ax.set_ylim(lo, hi)
        ax.text(0.99, 0.04, f"peaks clipped: {y.min():.3g} … {y.max():.3g}", transform=ax.transAxes, ha="right",
                va="bottom", fontsize=7, color="0.35")


def thrust_torques(run: Run, out: Path) -> Path | None:
    """For the control-oriented followers: thrust and torques over time.  No run logs the follower's
    own thrust/torque commands, so they come from the truth log's motors through the airframe's eq. (7)."""
    if not run.control_oriented:
        return None
    af = run.airframe()
    delivered, commanded = thrust_and_torques(run.truth, af)
    t = run.truth["t"]
    fig, axes = plt.subplots(4, 1, figsize=(9.0, 8.5), sharex=True)
    names = ("thrust T (N)", "roll torque τφ (N m)", "pitch torque τθ (N m)", "yaw torque τψ (N m)")
    for k, (ax, name) in enumerate(zip(axes, names)):
        shade_laps(ax, run, label_them=k == 0)
        mark_events(ax, run)
        line(ax, t, commanded[:, k], color="0.55", lw=0.7, label="from the motor commands (steady speeds)")
        line(ax, t, delivered[:, k], color=colour(run.follower), lw=1.0, label="from the motor speeds")
        ax.set_ylabel(name, fontsize=8)
        ax.grid(alpha=0.3)
        if k > 0:
            clip_to_bulk(ax, t, delivered[:, k], run.events().get("follow"))
    axes[0].axhline(af.weight, color=PATH_COLOUR, lw=0.8, ls="--", label=f"weight m g = {af.weight:.2f} N")
    axes[0].legend(loc="lower center", fontsize=7, ncol=3)
    axes[-1].set_xlabel("simulated time (s)")
    axes[0].set_title(f"{run.title}: thrust and torques (paper body frame)\ncomputed from the truth log's motors "
                      f"through the airframe's eq. (7) ({af.name}); the run does not log the follower's commands",
                      fontsize=9)
    fig.tight_layout()
    return save(fig, out)


def estimate_error(run: Run, out: Path) -> Path | None:
    """The autopilot's estimate minus the truth (both on the simulator's clock), when the EKF flew."""
    if run.estimate is None or len(run.estimate["t"]) < 2:
        return None
    est, truth = run.estimate, run.truth
    te = est["t"]
    errors = {axis: est[axis] - np.interp(te, truth["t"], truth[axis]) for axis in ("north", "east", "down")}
    norm = np.sqrt(sum(e ** 2 for e in errors.values()))
    yaw = np.degrees(wrap_pi(est["yaw"] - np.interp(te, truth["t"], np.unwrap(truth["yaw"]))))
    fig, (ax_p, ax_y) = plt.subplots(2, 1, figsize=(9.0, 6.0), sharex=True)
    for ax in (ax_p, ax_y):
        shade_laps(ax, run, label_them=ax is ax_p)
        mark_events(ax, run)
        ax.grid(alpha=0.3)
    for i, (axis, e) in enumerate(errors.items()):
        line(ax_p, te, e, color=AXIS_COLOURS[i], lw=0.8, label=axis)
    line(ax_p, te, norm, color="k", lw=1.0, label="|error|")
    ax_p.set_ylabel("position error (m, NED)")
    ax_p.legend(loc="upper right", fontsize=8, ncol=4)
    line(ax_y, te, yaw, color=AXIS_COLOURS[3], lw=0.8)
    ax_y.set_ylabel("yaw error (°)")
    ax_y.set_xlabel("simulated time (s)")
    rms = run.metrics.get("estimation_position_rms_m")
    span = "the last lap" if run.laps else "the whole flight (no lap flown)"  # tools.metrics' interval
    note = f"RMS over {span}: {rms:.3f} m (metrics.json)" if isinstance(rms, (int, float)) else "estimate minus truth"
    ax_p.set_title(f"{run.title}: the autopilot's estimate against the truth\n{note}", fontsize=10)
    fig.tight_layout()
    return save(fig, out)


def wind(run: Run, out: Path) -> Path | None:
    """The air's velocity at the vehicle (a velocity wind's log columns) and the wind force on it."""
    truth = run.truth
    has_air = all(truth.has(c) for c in AIR_VELOCITY_COLUMNS)
    force = truth.columns("wind_n", "wind_e", "wind_d")
    if not has_air and not np.any(force):
        return None
    t = truth["t"]
    panels = 2 if has_air else 1
    fig, axes = plt.subplots(panels, 1, figsize=(9.0, 3.2 * panels + 0.6), sharex=True, squeeze=False)
    axes = axes[:, 0]
    if has_air:
        for i, c in enumerate(AIR_VELOCITY_COLUMNS):
            line(axes[0], t, truth[c], color=AXIS_COLOURS[i], lw=0.8, label=("north", "east", "down")[i])
        axes[0].set_ylabel("air velocity (m/s, NED)")
        axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    for i, name in enumerate(("north", "east", "down")):
        line(axes[-1], t, force[:, i], color=AXIS_COLOURS[i], lw=0.8, label=name)
    axes[-1].set_ylabel("wind force (N, NED)")
    axes[-1].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("simulated time (s)")
    for ax in axes:
        shade_laps(ax, run, label_them=ax is axes[0])
        mark_events(ax, run)
        ax.grid(alpha=0.3)
    model = (truth.header.get("wind") or {}).get("model", "?")
    axes[0].set_title(f"{run.title}: wind ({model})", fontsize=10)
    fig.tight_layout()
    return save(fig, out)


#: (file name, what it shows, function): the order they are drawn and listed in
FIGURES: tuple[tuple[str, str, Callable[[Run, Path], Path | None]], ...] = (
    ("track_3d.png", "3D path and track", track_3d),
    ("distance_yaw.png", "distance and yaw error, laps shaded", distance_yaw),
    ("speed_altitude.png", "speed and altitude", speed_altitude),
    ("motors.png", "motor commands and speeds", motors),
    ("thrust_torques.png", "thrust and torques (control-oriented followers)", thrust_torques),
    ("estimate_error.png", "estimate minus truth (EKF runs)", estimate_error),
    ("wind.png", "wind at the vehicle", wind),
)


FIGURE_NAMES = tuple(Path(name).stem for name, _, _ in FIGURES)


def chosen_figures(only=None) -> list[tuple[str, str, Callable[[Run, Path], Path | None]]]:
    """FIGURES, or those named in ``only`` (``track_3d`` or ``track_3d.png``); RunFolderError on another name."""
    if not only:
        return list(FIGURES)
    wanted = {Path(name).stem for name in only}
    unknown = wanted - set(FIGURE_NAMES)
    if unknown:
        raise RunFolderError(f"no figure named {', '.join(sorted(unknown))} (figures: {', '.join(FIGURE_NAMES)})")
    return [f for f in FIGURES if Path(f[0]).stem in wanted]


def plot_run(folder: str | Path, out: str | Path | None = None, progress=None,
             only=None) -> list[tuple[Path, str]]:
    """Every figure the run has data for (or those of ``only`` among them), into ``out`` (default
    RUN_DIR/plots): [(file, what)].  ``progress(text)``, if given, hears what is being done
    (tools.progress.Progress.update)."""
    folder = Path(folder)
    out = Path(out) if out is not None else folder / PLOTS
    figures = chosen_figures(only)
    if progress:
        progress(f"plot {folder.name}: reading the truth log and the track")
    run = load_run(folder, None if progress is None else (lambda text: progress(f"plot {folder.name}: {text}")))
    written = []
    for k, (name, what, draw) in enumerate(figures):
        if progress:
            progress(f"plot {folder.name}: {name} ({k + 1}/{len(figures)})")
        path = draw(run, out / name)
        if path is not None:
            written.append((path, what))
    return written


def find_runs(folder: str | Path) -> list[Path]:
    """``folder`` itself if it is a run folder, else every run folder under it (sorted)."""
    folder = Path(folder)
    if is_run_folder(folder):
        return [folder]
    return sorted(p.parent for p in folder.rglob(RECORD) if PLOTS not in p.relative_to(folder).parts[:-1])


def plot_folder(folder: str | Path, out: str | Path | None = None, progress=None,
                only=None) -> tuple[list[tuple[Path, str]], list[str]]:
    """A run folder's figures (``only``: those named), or those of every run under ``folder``, each
    run in its own sub-folder of ``out`` (default FOLDER/plots/<the run's path under FOLDER>).
    Returns ([(file, what)], [why each run without figures has none])."""
    folder = Path(folder)
    out = Path(out) if out is not None else folder / PLOTS
    chosen_figures(only)  # a misspelt figure fails before any run is read
    runs = find_runs(folder)
    if not runs:
        raise RunFolderError(f"{folder}: no run folder here or below (none holds a {RECORD})")
    written, skipped = [], []
    for i, run_dir in enumerate(runs):
        target = out if run_dir == folder else out / run_dir.relative_to(folder)
        tell = None
        if progress:
            def tell(text, i=i):
                progress(f"run {i + 1}/{len(runs)} · {text}")
        try:
            written += plot_run(run_dir, target, tell, only)
        except RunFolderError as exc:
            skipped.append(str(exc))
    return written, skipped
