"""``quadpath experiment``: the survey's simulation campaigns (§5), flown on running stacks.

One module per campaign, each behind the ``Campaign`` template of ``base``:

* ``steady`` (§5.2, Table 6, Fig. 7), ``transient`` (§5.3, Figs 8-13: transient-x, transient-yaw),
  ``wind`` (§5.4, Table 7, Fig. 14), and ``evidence``, the runs behind the report's explanations of
  where we differ from the paper.

Runs are spread over ``--jobs`` Dask workers (``tools.runner.Runner``: a local cluster on 127.0.0.1,
or ``--scheduler`` an existing one), each keeping a stack warm; every run is lockstep and measured on
its own clock, so which worker flies a run changes nothing in its result.  Layout of ``--out DIR``::

    DIR/results.json, DIR/report.md         every campaign found in DIR, tables beside the paper's
    DIR/<campaign>/results.json             that campaign's runs, metrics, indicators and tables
    DIR/<campaign>/*.png                    its figures
    DIR/<campaign>/series/<run>.csv         per-run time series (t, x, y, z, γ, d, yaw error, speed, u_m)
    DIR/<campaign>/runs/<run>/              flight record and spec of each run (truth log: --keep-truth)
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from guidance.followers import FOLLOWERS
from tools.experiments.base import Campaign, Context, json_default
from tools.experiments.evidence import EvidenceCampaign
from tools.experiments.steady import SteadyCampaign
from tools.experiments.transient import TransientXCampaign, TransientYawCampaign
from tools.experiments.wind import WindCampaign
from tools.runner import Runner

log = logging.getLogger(__name__)

CAMPAIGN_ORDER = ("steady", "transient-x", "transient-yaw", "wind", "evidence")
CAMPAIGNS: dict[str, Campaign] = {c.name: c for c in (SteadyCampaign(), TransientXCampaign(),
                                                       TransientYawCampaign(), WindCampaign(), EvidenceCampaign())}


def load_results(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def plan(names: list[str], out: Path, followers: list[str], campaigns: dict[str, Campaign],
         d_ss_given: bool = False) -> tuple[list[str], dict]:
    """The campaigns to fly, steady first when another needs its d_ss and DIR has none for every
    follower, and the earlier results of DIR that are reused."""
    reused = {}
    if any(campaigns[n].needs_steady for n in names) and "steady" not in names and not d_ss_given:
        steady = load_results(out / "steady" / "results.json")
        have = set((steady or {}).get("table6", {}))
        if steady and set(followers) <= have:
            reused["steady"] = steady
            log.info("reusing %s for d_ss", out / "steady" / "results.json")
        else:
            names = ["steady", *names]
    return [n for n in CAMPAIGN_ORDER if n in names], reused


def run_campaigns(names: list[str], out: Path, followers: list[str], jobs: int, log_level: str = "WARNING",
                  campaigns: dict[str, Campaign] | None = None, d_ss: dict[str, float] | None = None,
                  sensors: str = "ideal", scheduler: str | None = None) -> dict:
    """Fly ``names`` into ``out``; write DIR/results.json and DIR/report.md; return the results.

    ``campaigns`` replaces some of the paper's campaign definitions (e.g. a shorter sweep); ``d_ss``
    gives eq. (47)'s steady-state distances instead of flying the steady campaign; ``sensors`` is the
    sensor profile every run flies on (the paper's: ideal); ``scheduler`` (tcp://HOST:PORT) flies them on
    that Dask cluster instead of ``jobs`` local workers."""
    from tools.report import write_report

    campaigns = {**CAMPAIGNS, **(campaigns or {})}

    unknown = [f for f in followers if f not in FOLLOWERS]
    if unknown:
        raise ValueError(f"unknown followers {unknown} (known: {', '.join(FOLLOWERS)})")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    names, reused = plan(names, out, followers, campaigns, d_ss is not None)
    t0 = time.perf_counter()
    with Runner(out / "stacks", jobs, log_level, sensors, scheduler) as pool:
        ctx = Context(out, list(followers), pool, dict(reused), d_ss)
        for name in names:
            ctx.results[name] = campaigns[name].run(ctx)
        workers = pool.workers
    wall = time.perf_counter() - t0
    everything = {}
    for name in CAMPAIGN_ORDER:  # whatever DIR holds, this invocation's results taking precedence
        found = ctx.results.get(name) or load_results(out / name / "results.json")
        if found:
            everything[name] = found
    summary = {"campaigns": everything, "flown": names, "reused": sorted(reused), "jobs": workers,
               "wall_time_s": wall, "followers": list(followers)}
    (out / "results.json").write_text(json.dumps(summary, indent=2, default=json_default))
    write_report(out, summary)
    return summary


def drop_truth_logs(out: Path, names: list[str]) -> None:
    """The truth logs (3.5 MB a run) were read into the CSV series, results and report; a campaign
    keeps them only when asked (``--keep-truth``): ``all`` would otherwise leave some 400 MB."""
    for name in names:
        for log_file in (out / name / "runs").glob("*/truth.bin"):
            log_file.unlink()
