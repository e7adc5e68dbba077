"""**wind** (§5.4, Table 7, Fig. 14): 100 s on the helix in the paper's time-varying wind, one seed
for every follower; besides Table 7's columns, the distance to the whole path and how far each
follower gives way to a steady force (``wind_sensitivity``)."""

from __future__ import annotations

import numpy as np

from guidance.followers import follower_params
from quadpath_interfaces.airframe import DEFAULT_AIRFRAME, load_airframe
from quadpath_interfaces.frames import flip_xy, wrap_pi
from sitl.wind import PaperWind
from tools.experiments.base import (
    HELIX,
    HELIX_RADIUS_M,
    PATH_START,
    TANGENT_YAW_DEG,
    Campaign,
    failed_figure,
    hover_spec,
)
from tools.metrics import PAPER_TABLE7, Track
from tools.runner import Job, RunOutcome

WIND_DURATION_S = 100.0  # §5.4
WIND_SEED = 1  # one wind history, the same for every follower
WIND_MODEL = {"model": "paper", "seed": WIND_SEED}
WIND_PERIOD_S = PaperWind(WIND_SEED).period  # §5.4: magnitude and direction redrawn every 10 s
SETTLED_FRACTION = 0.5  # the quasi-static fit uses the second half of each wind period
ANYWHERE_DIFFERS_M = 0.01  # plot the whole-path distance of a follower when it differs by this much
TABLE7_KEYS = ("mean_distance_m", "mean_abs_yaw_error_deg", "mean_speed_mps", "gamma_travelled", "max_distance_m",
               "mean_yaw_error_deg", "control_effort")


def nearest_anywhere(track: Track) -> tuple[np.ndarray, np.ndarray]:
    """Distance and yaw error (rad) to the closest point of the *whole* path, for comparison with
    the track's forward-only closest point (Algorithms 3-4's search, which ``Track`` uses): a vehicle
    pushed backwards along the path keeps its forward-only γ, and its distance to that point grows
    faster than its distance to the path."""
    path = track.path
    n = len(track)
    distance, heading = np.empty(n), np.empty(n)
    for i, p in enumerate(track.position):
        c = path.closest((float(p[0]), float(p[1]), float(p[2])))
        distance[i], heading[i] = c.distance, path.heading(c.gamma)
    yaw = track.yaw_error + np.array([path.heading(float(g)) for g in track.gamma])  # the vehicle's yaw
    return distance, wrap_pi(yaw - heading)


def wind_sensitivity(outcome: RunOutcome) -> dict:
    """How a follower gives way to a steady force: least-squares slopes, over the settled half of
    each wind period, of the radial offset ρ − A against the radial wind acceleration F_r/m, and of
    the horizontal speed along the path minus V_path against the tangential one F_t/m.  For FL the
    model-based outputs do not see the force, and eq. (43)'s chains settle at ξ11 = −K13 ξ13 / K11,
    η12 − V = K33 η13 / K32 with ξ13, η13 = −(the force's acceleration): slopes K13/K11 (s²) and
    K33/K32 (s) (report.md, Table 7)."""
    tr = outcome.track
    t = outcome.t
    mass = load_airframe(outcome.job.airframe).mass
    x, y = tr.position[:, 0], tr.position[:, 1]
    phi = np.arctan2(y, x)
    e_r = np.stack((np.cos(phi), np.sin(phi)), axis=1)
    e_t = np.stack((-np.sin(phi), np.cos(phi)), axis=1)  # the direction of increasing γ
    force = np.stack(flip_xy(outcome.wind_force_ne[:, 0], outcome.wind_force_ne[:, 1]), axis=1)  # paper frame
    velocity = np.stack((np.gradient(x, t), np.gradient(y, t)), axis=1)
    a_r, a_t = np.sum(force * e_r, axis=1) / mass, np.sum(force * e_t, axis=1) / mass
    settled = (t % WIND_PERIOD_S) >= SETTLED_FRACTION * WIND_PERIOD_S
    params = outcome.record.params
    v_path = float(params.get("v_path_mps", follower_params(outcome.job.follower)["v_path_mps"]))
    radial = np.hypot(x, y) - HELIX_RADIUS_M
    along = np.sum(velocity * e_t, axis=1) - v_path

    def slope(u, v):
        u, v = u[settled], v[settled]
        return float(np.polyfit(u, v, 1)[0]) if len(u) > 2 and np.ptp(u) > 0 else None

    return {"radial_offset_per_wind_accel_s2": slope(a_r, radial),
            "speed_deficit_per_wind_accel_s": slope(a_t, along)}


def fl_static_response(airframe: str = DEFAULT_AIRFRAME) -> dict:
    """What eq. (43) with Table 4's gains predicts for a steady force FL does not model (see
    ``wind_sensitivity``): the slopes, and the headwind that cancels V_path, m V_path K32 / K33."""
    k = follower_params("feedback-linearisation")
    radial, speed = k["k13"] / k["k11"], k["k33"] / k["k32"]
    return {"radial_offset_per_wind_accel_s2": radial, "speed_deficit_per_wind_accel_s": speed,
            "stall_headwind_n": load_airframe(airframe).mass * k["v_path_mps"] / speed,
            "v_path_mps": k["v_path_mps"]}


class WindCampaign(Campaign):
    name = "wind"
    title = f"Time-varying wind, {WIND_DURATION_S:g} s (§5.4, Table 7, Fig. 14)"

    def jobs(self, ctx, out):
        return [Job(self.name, f, f"wind seed {WIND_SEED}", None,
                    hover_spec(f"wind-{f}", f, PATH_START, TANGENT_YAW_DEG, WIND_DURATION_S, wind=WIND_MODEL),
                    out / "runs" / f) for f in ctx.followers]

    def key_figure(self, ctx, outcome):
        if not outcome.ok:
            return failed_figure(outcome.failure)
        tr = outcome.track
        return f"d {np.mean(tr.distance):.3f} m, γ {tr.gamma[-1] - tr.gamma[0]:.2f}"

    def analyse(self, ctx, out, outcomes, runs):
        from tools import plots  # matplotlib only when a campaign draws

        table = {}
        anywhere: dict[str, np.ndarray] = {}
        for run, o in zip(runs, outcomes):
            if not o.ok:
                table[o.job.follower] = {"ours": {"failure": o.failure}, "paper": PAPER_TABLE7.get(o.job.follower)}
                continue
            seg = o.track.segment(0, len(o.track))
            ours = {k: seg[k] for k in TABLE7_KEYS}
            anywhere_d, anywhere_yaw = nearest_anywhere(o.track)
            if np.max(np.abs(anywhere_d - o.track.distance)) > ANYWHERE_DIFFERS_M:
                anywhere[o.job.follower] = anywhere_d
            ours["mean_distance_anywhere_m"] = float(np.mean(anywhere_d))
            ours["mean_abs_yaw_error_anywhere_deg"] = float(np.degrees(np.mean(np.abs(anywhere_yaw))))
            ours["gamma_stalled_s"] = float(np.sum(np.diff(o.t)[np.diff(o.track.gamma) <= 0.0]))
            ours.update(wind_sensitivity(o))
            run["wind_metrics"] = ours
            table[o.job.follower] = {"ours": ours, "paper": PAPER_TABLE7.get(o.job.follower)}
        figures = []
        ok = [o for o in outcomes if o.ok]
        if ok:
            figures.append(plots.wind_figure(out / "fig14_wind.png", ok[0].t, ok[0].wind_force_ne,
                                             [(o.job.follower, o.t, o.track.distance) for o in ok], WIND_SEED,
                                             [(o.job.follower, o.t, anywhere[o.job.follower]) for o in ok
                                              if o.job.follower in anywhere]))
            figures.append(plots.trajectory_3d(out / "wind_trajectories_3d.png",
                                               f"{WIND_DURATION_S:g} s in the paper's wind (seed {WIND_SEED})",
                                               HELIX, [plots.Trajectory(o.job.follower, o.track.position, None)
                                                       for o in ok], gamma_end=max(o.track.gamma[-1] for o in ok),
                                               convergence=False))
            figures.append(plots.table_comparison(
                out / "table7_comparison.png", "Table 7: ours beside the paper's",
                {f: v["ours"] for f, v in table.items()}, {f: v["paper"] for f, v in table.items()},
                [("mean_distance_m", "mean distance (m)", True),
                 ("mean_abs_yaw_error_deg", "mean |yaw error| (deg)", False),
                 ("mean_speed_mps", "mean speed (m/s)", False), ("gamma_travelled", "path travelled γ (rad)", False),
                 ("mean_distance_anywhere_m", "mean distance to the whole path (m; paper: its mean distance)", True,
                  "mean_distance_m")]))
        wind = ok[0].wind_force_ne if ok else None
        wind_summary = None
        if wind is not None:
            magnitude = np.hypot(wind[:, 0], wind[:, 1])
            wind_summary = {"mean_force_n": float(np.mean(magnitude)), "max_force_n": float(np.max(magnitude)),
                            "mean_heading_deg": float(np.degrees(np.mean(np.arctan2(wind[:, 1], wind[:, 0]))))}
        return {"table7": table, "seed": WIND_SEED, "duration_s": WIND_DURATION_S, "wind": wind_summary,
                "fl_static_response": fl_static_response(), "figures": [p.name for p in figures if p]}
