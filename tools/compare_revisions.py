"""Before/after, side by side: the same lockstep flights flown by two checkouts in interleaved rounds.

    git worktree add /tmp/before <commit>
    python -m tools.compare_revisions --before /tmp/before [--rounds 3] [--followers nlgl backstepping]

Each round measures the physics alone (this checkout's simulator step, in process), then flies one
helix lap per follower with the *before* tree and with this one (``python -m tools.cli fly`` with
``PYTHONPATH`` set to each tree, so every process of the stack runs that tree's code).  The table
gives, per follower, the median real-time factor of each, their ratio, and each one's ratio to the
physics alone of its round: drifts of a shared machine fall on both sides alike.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from tools.bench import _median, physics_alone_rtf

HERE = Path(__file__).resolve().parents[1]


def fly_rtf(tree: Path, follower: str, out: Path, extra: tuple[str, ...] = ()) -> float | None:
    """One lockstep helix lap flown by ``tree``'s code; its real-time factor (None if it failed).
    ``extra``: more ``quadpath fly`` arguments, the same for both trees."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    metrics = out / "metrics.json"
    cmd = [sys.executable, "-m", "tools.cli", "fly", "--follower", follower, "--path", "helix", "--laps", "1",
           "--out", str(out), "--json", str(metrics), *extra]
    done = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, timeout=1800)
    if done.returncode != 0 or not metrics.exists():
        print(f"  {tree}: {follower} failed (exit {done.returncode})", file=sys.stderr)
        return None
    m = json.loads(metrics.read_text())
    return m.get("realtime_factor") if m.get("completed") else None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.compare_revisions", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", type=Path, required=True, help="a checkout of the revision to compare against")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--followers", nargs="*", default=["nlgl", "backstepping"])
    ap.add_argument("--json", type=Path, help="write every measurement here")
    ap.add_argument("--signing-key", type=Path, metavar="FILE",
                    help="fly MAVLink 2 signed stacks with this key (quadpath keygen FILE)")
    args = ap.parse_args(argv)
    extra = ("--signing-key", str(args.signing_key.resolve())) if args.signing_key else ()
    trees = {"before": args.before.resolve(), "after": HERE}
    rows = []
    with tempfile.TemporaryDirectory(prefix="quadpath-compare-") as tmp:
        for r in range(args.rounds):
            row = {"physics_rtf": physics_alone_rtf(), "flights": {}}
            for f in args.followers:
                order = ("before", "after") if r % 2 == 0 else ("after", "before")  # neither always goes first
                for side in order:
                    rtf = fly_rtf(trees[side], f, Path(tmp) / f"r{r}-{side}-{f}", extra)
                    row["flights"].setdefault(f, {})[side] = rtf
                    print(f"round {r + 1}/{args.rounds}  {f:<22} {side:<6} {rtf or 0:5.1f}× real time "
                          f"(physics alone {row['physics_rtf']:.1f}×)", flush=True)
            rows.append(row)
    print(f"\n{'follower':<22} {'before ×':>9} {'after ×':>8} {'after/before':>13} "
          f"{'before/physics':>15} {'after/physics':>14}")
    summary = {}
    for f in args.followers:
        b = [row["flights"][f]["before"] for row in rows if row["flights"][f]["before"]]
        a = [row["flights"][f]["after"] for row in rows if row["flights"][f]["after"]]
        speedup = [row["flights"][f]["after"] / row["flights"][f]["before"] for row in rows
                   if row["flights"][f]["after"] and row["flights"][f]["before"]]
        b_phys = [row["flights"][f]["before"] / row["physics_rtf"] for row in rows if row["flights"][f]["before"]]
        a_phys = [row["flights"][f]["after"] / row["physics_rtf"] for row in rows if row["flights"][f]["after"]]
        summary[f] = {"before_rtf": _median(b), "after_rtf": _median(a), "speedup": _median(speedup),
                      "before_over_physics": _median(b_phys), "after_over_physics": _median(a_phys)}
        s = summary[f]
        print(f"{f:<22} {s['before_rtf'] or 0:9.1f} {s['after_rtf'] or 0:8.1f} {s['speedup'] or 0:13.2f} "
              f"{s['before_over_physics'] or 0:15.2f} {s['after_over_physics'] or 0:14.2f}")
    print(f"physics alone: median {_median([row['physics_rtf'] for row in rows]):.1f}× real time")
    if args.json:
        args.json.write_text(json.dumps({"rounds": rows, "summary": summary}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
