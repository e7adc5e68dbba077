"""The figures: matplotlib PNGs, one function per figure, each writing one file and returning its path.

* ``style``: the followers' names and colours and how every figure looks;
* ``paper``: the survey's campaigns (Figs 7–14, Tables 6–7 beside the paper's, the evidence runs);
* ``leaderboard``: every follower on every path (small multiples, the ranking);
* ``run``: the figures of one run folder (``quadpath plot``), imported on its own.
"""

from tools.plots.paper import (
                               Trajectory,
                               distance_time,
                               drag_evidence,
                               indicator_panels,
                               lookahead_sweep,
                               steady_lap,
                               table_comparison,
                               trajectory_3d,
                               wind_figure,
)
from tools.plots.style import colour, label

__all__ = ["Trajectory", "colour", "distance_time", "drag_evidence", "indicator_panels", "label", "lookahead_sweep",
           "steady_lap", "table_comparison", "trajectory_3d", "wind_figure"]
