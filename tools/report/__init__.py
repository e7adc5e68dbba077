"""``report.md`` of an experiment folder: our tables beside the paper's, the figures, and where we
differ and why, each claim quoting the run it comes from.

Everything here is read from the campaigns' results (``tools.experiments``); nothing is flown.  The
explanations are written against the numbers: each section computes its claims as data from the
results and the paper's tables (a frozen dataclass of findings), then writes them from short
templates, so the text stays true when the numbers change.  One module per section.
"""

from __future__ import annotations

from pathlib import Path

from tools.report.evidence import evidence_section
from tools.report.steady import steady_section
from tools.report.transient import transient_section
from tools.report.wind import wind_section


def write_report(out: Path, summary: dict) -> Path:
    c = summary["campaigns"]
    lines = ["# quadpath: the survey's simulation campaigns (§5)", "",
             ("Reproduction of §5 of *A Survey of Path Following Control Strategies for UAVs Focused on Quadrotors* "
             "on quadpath's MAVLink SITL stack (simulator, autopilot and guidance as separate processes, lockstep, "
             "1 ms physics, 250 Hz HIL).  All metrics come from the simulator's ground-truth log, in the paper's frame "
             "(x, y, z) = (north, −east, −down).  Plant: Table 5 airframe, no drag unless said; followers: Table 4 "
             "parameters, the consistent reading of each misprint (`guidance/followers/table4.toml`, "
             "paper-errata.md)."), "",
             f"This folder: campaigns {', '.join(c)}; flown by this invocation: {', '.join(summary.get('flown', []))}"
             + (f"; reused: {', '.join(summary['reused'])}" if summary.get("reused") else "") +
             f"; {summary.get('jobs')} stack(s) in parallel; {summary.get('wall_time_s', 0):.0f} s of wall time.  "
             "Every run's metrics: `results.json`; per-campaign results and figures in the sub-folders.", ""]
    failed = [(name, r) for name, res in c.items() for r in res.get("failed_runs", [])]
    if failed:
        lines += ["**Failed runs:** " + ", ".join(f"{n}/{r}" for n, r in failed), ""]
    if "steady" in c:
        lines += steady_section(c["steady"], c.get("evidence"))
    if "transient-x" in c:
        lines += transient_section("transient-x", c["transient-x"])
    if "transient-yaw" in c:
        lines += transient_section("transient-yaw", c["transient-yaw"])
    if "wind" in c:
        lines += wind_section(c["wind"])
    if "evidence" in c:
        lines += evidence_section(c["evidence"])
    path = Path(out) / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
