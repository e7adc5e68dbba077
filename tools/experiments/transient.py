"""**transient-x** and **transient-yaw** (§5.3, Figs 8-13): the indicators of eqs. (47)-(50) against
each follower's own steady-state distance d_ss (and the paper's, Table 6, for comparison).

* transient-x: start at x = 0.5 k m (k = 1..12), y = 0, z = 3 m;
* transient-yaw: start at the path start, yaw 0..180° in 22.5° steps.
"""

from __future__ import annotations

import math

import numpy as np

from guidance.followers import follower_params, make_follower
from guidance.paths import path_from_description
from quadpath_interfaces.records import VehicleState
from tools.campaign import helix_description
from tools.experiments.base import (
    GEOMETRIC,
    HELIX,
    PATH_START,
    TANGENT_YAW_DEG,
    Campaign,
    failed_figure,
    hover_spec,
)
from tools.indicators import (
    CONVERGENCE_FACTOR,
    MIN_CONVERGED_TAIL_S,
    TransientIndicators,
    control_effort,
    transient_indicators,
)
from tools.metrics import PAPER_TABLE6
from tools.runner import Job, RunOutcome

TRANSIENT_X0_STEP_M = 0.5  # x = 0.5 k ...
TRANSIENT_X0_COUNT = 12  # ... k = 1..12
TRANSIENT_YAW_STEP_DEG = 22.5
TRANSIENT_YAW_MAX_DEG = 180.0
# "one lap" (~40 s) is not always enough for the geometric followers' slowly decaying oscillation to
# settle below 10 d_ss (eq. 47); 60 s leaves every run a converged tail long enough to believe.
TRANSIENT_DURATION_S = 60.0
FIGURE_X0_M = (0.5, 6.0)  # Figs 9 and 10
FIGURE_YAW_DEG = (0.0, 180.0)  # Figs 12 and 13
# the first moments of a run, when a follower's first command replaces the hover command: the
# control-oriented followers jump there, and eq. (49)'s mean over a short convergence period shows it
START_KICK_S = 1.0
LAST_SECONDS_S = 10.0  # the window of a run's final yaw error


# --- initial states -------------------------------------------------------------------------------
def vtp_facing_yaw_deg(follower: str, position: tuple[float, float, float], params: dict | None = None) -> float:
    """The yaw (paper frame, deg) that faces a geometric follower's VTP at ``position``, from the
    follower's own code: its first ``update`` from that state returns ψ_ref (line 8 / line 5)."""
    path = path_from_description(helix_description())
    f = make_follower(follower, path, follower_params(follower, overrides=params))
    state = VehicleState(0.0, *position, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.radians(TANGENT_YAW_DEG))
    f.reset(state)
    return math.degrees(f.update(state).yaw)


def transient_start_yaw_deg(follower: str, position: tuple[float, float, float]) -> float:
    """§5.3: 90° for BS and FL, facing the VTP for the geometric followers (least initial yaw error)."""
    return vtp_facing_yaw_deg(follower, position) if follower in GEOMETRIC else TANGENT_YAW_DEG


# --- the campaigns --------------------------------------------------------------------------------
class TransientCampaign(Campaign):
    needs_steady = True
    quantity = ""  # what the initial condition sweeps
    unit = ""
    paper_figure_values: tuple = ()  # the initial conditions of the paper's 3-D figures ...
    figure_numbers: tuple = ()  # ... and their numbers
    indicator_figure = ""

    def __init__(self, values: list[float] | None = None, duration_s: float = TRANSIENT_DURATION_S):
        self.values = list(values) if values is not None else self.paper_values()
        self.duration_s = float(duration_s)

    def paper_values(self) -> list[float]:
        raise NotImplementedError

    def initial_conditions(self) -> list[float]:
        return self.values

    def figure_values(self) -> tuple:
        """The paper's 3-D figures' initial conditions, or the sweep's ends when it lacks them."""
        if all(v in self.values for v in self.paper_figure_values):
            return self.paper_figure_values
        return (self.values[0], self.values[-1]) if len(self.values) > 1 else tuple(self.values)

    def start(self, follower: str, value: float) -> tuple[tuple[float, float, float], float]:
        """(position, yaw deg), paper frame."""
        raise NotImplementedError

    def label(self, value: float) -> str:
        return f"{self.quantity} = {value:g} {self.unit}"

    def jobs(self, ctx, out):
        jobs = []
        for value in self.initial_conditions():
            for f in ctx.followers:
                position, yaw = self.start(f, value)
                tag = f"{self.name}-{f}-{value:g}"
                condition = f"{self.label(value)}, yaw {yaw:.1f}°" if yaw != value else self.label(value)
                jobs.append(Job(self.name, f, condition, value, hover_spec(tag, f, position, yaw, self.duration_s),
                                out / "runs" / tag))
        return jobs

    def indicators(self, outcome: RunOutcome, d_ss: float | None) -> TransientIndicators | None:
        if not outcome.ok or d_ss is None:
            return None
        tr = outcome.track
        return transient_indicators(outcome.t, tr.distance, tr.gamma, tr.commands, d_ss)

    def key_figure(self, ctx, outcome):
        if not outcome.ok:
            return failed_figure(outcome.failure)
        ind = self.indicators(outcome, ctx.steady_distance().get(outcome.job.follower))
        if ind is None:
            return "no d_ss"
        return f"t_conv {ind.t_conv_s:.2f} s" if ind.converged else f"not converged in {self.duration_s:g} s"

    def analyse(self, ctx, out, outcomes, runs):
        from tools import plots  # matplotlib only when a campaign draws

        d_own = ctx.steady_distance()
        d_paper = {f: PAPER_TABLE6[f]["mean_distance_m"] for f in PAPER_TABLE6}
        table: dict[str, dict] = {}
        for run, o in zip(runs, outcomes):
            own = self.indicators(o, d_own.get(o.job.follower))
            paper = self.indicators(o, d_paper.get(o.job.follower))
            run["start_yaw_paper_deg"] = -o.job.spec.yaw_deg
            run["indicators"] = own.as_dict() if own else None
            run["indicators_paper_d_ss"] = paper.as_dict() if paper else None
            if o.ok:
                run["c_eff_split_pct_per_s"] = effort_split(o, own)
                run["final_distance_m"] = float(o.track.distance[-1])
                run["max_abs_yaw_error_last_10s_deg"] = float(np.degrees(np.max(np.abs(
                    o.track.yaw_error[o.t >= o.t[-1] - LAST_SECONDS_S]))))
            entry = table.setdefault(o.job.follower, {"values": [], "own_d_ss": [], "paper_d_ss": []})
            entry["values"].append(o.job.value)
            entry["own_d_ss"].append(run["indicators"])
            entry["paper_d_ss"].append(run["indicators_paper_d_ss"])
        figures = [
            plots.indicator_panels(out / f"{self.indicator_figure}_indicators.png",
                                   f"{self.title}: indicators of eqs. (47)-(50), d_ss from our steady campaign",
                                   f"initial {self.quantity} ({self.unit})",
                                   {f: (v["values"], v["own_d_ss"]) for f, v in table.items()}),
            plots.indicator_panels(out / f"{self.indicator_figure}_indicators_paper_dss.png",
                                   f"{self.title}: the same with the paper's d_ss (Table 6)",
                                   f"initial {self.quantity} ({self.unit})",
                                   {f: (v["values"], v["paper_d_ss"]) for f, v in table.items()}),
        ]
        for value, number in zip(self.figure_values(), self.figure_numbers):
            chosen = [(o, run) for o, run in zip(outcomes, runs) if o.ok and o.job.value == value]
            if not chosen:
                continue
            trajectories = [plots.Trajectory(o.job.follower, o.track.position,
                                             _conv_index(o, run["indicators"])) for o, run in chosen]
            figures.append(plots.trajectory_3d(
                out / f"fig{number:02d}_{self.name}_{value:g}_3d.png",
                f"Fig. {number}: {self.label(value)} — circles: convergence (eq. 47); solid before, dotted after",
                HELIX, trajectories))
            figures.append(plots.distance_time(
                out / f"{self.name}_{value:g}_distance.png",
                f"Distance to the path, {self.label(value)}; dashed: 10 d_ss (eq. 47)",
                [(o.job.follower, o.t, o.track.distance) for o, _ in chosen],
                thresholds={o.job.follower: run["indicators"]["threshold_m"] for o, run in chosen
                            if run["indicators"]}))
        return {"table": table, "d_ss_own_m": d_own, "d_ss_paper_m": {f: d_paper[f] for f in ctx.followers},
                "duration_s": self.duration_s, "convergence_factor": CONVERGENCE_FACTOR,
                "min_converged_tail_s": MIN_CONVERGED_TAIL_S,
                "c_eff_window": "[t_init, t_conv] (the convergence period, as Fig. 8); c_eff_run_pct_per_s: whole run",
                "figures": [p.name for p in figures if p]}


def effort_split(outcome: RunOutcome, indicators: TransientIndicators | None) -> dict:
    """Eq. (49) over the first ``START_KICK_S`` and over the rest of the convergence period."""
    t, u = outcome.t, outcome.track.commands
    k_kick = int(np.searchsorted(t, START_KICK_S))
    out = {"first_s": control_effort(t, u, 0, k_kick)}
    if indicators and indicators.converged:
        k = int(np.searchsorted(t, indicators.t_conv_s - 1e-9))
        out["rest_of_convergence"] = control_effort(t, u, k_kick, k) if k > k_kick else None
    return out


def _conv_index(outcome: RunOutcome, indicators: dict | None) -> int | None:
    if not indicators or not indicators["converged"]:
        return None
    return int(np.searchsorted(outcome.t, indicators["t_conv_s"] - 1e-9))


class TransientXCampaign(TransientCampaign):
    name = "transient-x"
    title = "Transient regime, initial x"
    quantity, unit = "x0", "m"
    paper_figure_values, figure_numbers = FIGURE_X0_M, (9, 10)
    indicator_figure = "fig08"

    def paper_values(self):
        return [TRANSIENT_X0_STEP_M * k for k in range(1, TRANSIENT_X0_COUNT + 1)]

    def start(self, follower, value):
        position = (value, 0.0, PATH_START[2])
        return position, transient_start_yaw_deg(follower, position)


class TransientYawCampaign(TransientCampaign):
    name = "transient-yaw"
    title = "Transient regime, initial yaw"
    quantity, unit = "yaw0", "deg"
    paper_figure_values, figure_numbers = FIGURE_YAW_DEG, (12, 13)
    indicator_figure = "fig11"

    def paper_values(self):
        steps = round(TRANSIENT_YAW_MAX_DEG / TRANSIENT_YAW_STEP_DEG)
        return [TRANSIENT_YAW_STEP_DEG * k for k in range(steps + 1)]

    def start(self, follower, value):
        return PATH_START, value
