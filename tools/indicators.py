"""The survey's performance indicators, eqs. (47)-(50), on a run's time series.

One place for them: the experiments' transient indicators and ``Track.segment``'s control effort
(eq. 49 over a lap) are computed by the same functions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

CONVERGENCE_FACTOR = 10.0  # eq. (47): converged while d < 10 d_ss
# eq. (47) asks d < 10 d_ss for *all* later t; a run is finite, so a crossing in its last seconds is
# not evidence of convergence.  Require this much converged time before the run ends.
MIN_CONVERGED_TAIL_S = 5.0


@dataclass(frozen=True)
class TransientIndicators:
    threshold_m: float  # 10 d_ss
    converged: bool
    t_conv_s: float | None  # eq. (47), from the run's start
    d_int_m_s: float | None  # eq. (48)
    c_eff_pct_per_s: float | None  # eq. (49), over [t_init, t_conv]
    gamma_conv_rad: float | None  # eq. (50): radians = arc in units of the radius A
    c_eff_run_pct_per_s: float | None  # eq. (49) over the whole run, for comparison

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def convergence_index(t: np.ndarray, d: np.ndarray, threshold: float,
                      min_tail_s: float = MIN_CONVERGED_TAIL_S) -> int | None:
    """Eq. (47): the first sample k with d < threshold at every sample from k on, or None if the run
    never gets there or ends less than ``min_tail_s`` after it."""
    above = np.nonzero(~(d < threshold))[0]  # NaN counts as not converged
    k = 0 if len(above) == 0 else int(above[-1]) + 1
    if k >= len(t) or t[-1] - t[k] < min_tail_s:
        return None
    return k


def distance_integral(t: np.ndarray, d: np.ndarray, k: int) -> float:
    """Eq. (48): ∫ d dt from the run's start to sample k (trapezoids)."""
    if k <= 0:
        return 0.0
    return float(np.sum(0.5 * (d[1:k + 1] + d[:k]) * np.diff(t[:k + 1])))


def control_effort(t: np.ndarray, commands: np.ndarray, i0: int, i1: int) -> float | None:
    """Eq. (49): mean over [t_i0, t_i1] of (Σ_i |du_mi/dt|) / 4, motor commands in %; the derivative
    is the finite difference between consecutive samples.  None when the window has no interval."""
    if i1 <= i0:
        return None
    du_dt = np.abs(np.diff(commands[i0:i1 + 1], axis=0)) / np.diff(t[i0:i1 + 1])[:, None]
    return float(np.mean(du_dt.sum(axis=1) / commands.shape[1]))


def transient_indicators(t: np.ndarray, d: np.ndarray, gamma: np.ndarray, commands: np.ndarray,
                         d_ss: float, factor: float = CONVERGENCE_FACTOR,
                         min_tail_s: float = MIN_CONVERGED_TAIL_S) -> TransientIndicators:
    """Eqs. (47)-(50) of one run; ``t`` from the run's start (t_init = t[0])."""
    t = np.asarray(t, dtype=float) - float(t[0])
    threshold = factor * d_ss
    c_run = control_effort(t, commands, 0, len(t) - 1)
    k = convergence_index(t, d, threshold, min_tail_s)
    if k is None:
        return TransientIndicators(threshold, False, None, None, None, None, c_run)
    return TransientIndicators(threshold, True, float(t[k]), distance_integral(t, d, k),  # eq. (48)
                               control_effort(t, commands, 0, k), float(gamma[k]), c_run)  # eqs. (49), (50)
