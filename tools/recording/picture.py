"""A still of what the live view's 3D scene shows, drawn with matplotlib from an MCAP recording (the
README's picture: there is no display here to screenshot Foxglove): the path, the vehicle's track and
its last pose, the virtual target, the wind arrows.  Scene frame: the paper's z-up world frame.

    python -m tools.recording.picture FILE.mcap OUT.png
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from mcap.reader import make_reader

from tools.plots.style import DPI, PATH_COLOUR, plt

WIND_ARROWS = 12  # drawn along the flight, evenly in time
TARGETS = 40


def read_scene(path: str | Path) -> dict:
    out = {"path": [], "track": [], "targets": [], "wind": []}
    topics = ["/scene/path", "/vehicle/pose", "/scene/target", "/scene/wind"]
    with open(path, "rb") as fh:
        for _, channel, message in make_reader(fh).iter_messages(topics=topics, log_time_order=True):
            body = json.loads(message.data)
            if channel.topic == "/scene/path":
                out["path"] = [(p["x"], p["y"], p["z"]) for p in body["entities"][0]["lines"][0]["points"]]
            elif channel.topic == "/vehicle/pose":
                p = body["pose"]["position"]
                out["track"].append((message.log_time, p["x"], p["y"], p["z"]))
            elif channel.topic == "/scene/target":
                p = body["entities"][0]["spheres"][0]["pose"]["position"]
                out["targets"].append((p["x"], p["y"], p["z"]))
            else:
                a = body["entities"][0]["arrows"][0]
                length = a["shaft_length"] + a["head_length"]
                out["wind"].append((a["pose"]["position"], a["pose"]["orientation"], length))
    return out


def _direction(q: dict) -> tuple[float, float, float]:
    """+x turned by the quaternion (an ArrowPrimitive's direction)."""
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    return 1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)


def render(mcap_path: str | Path, png_path: str | Path, title: str | None = None) -> Path:
    scene = read_scene(mcap_path)
    fig = plt.figure(figsize=(7.5, 6.5))
    ax = fig.add_subplot(projection="3d")
    if scene["path"]:
        xs, ys, zs = zip(*scene["path"])
        ax.plot(xs, ys, zs, color=PATH_COLOUR, lw=1.2, ls="--", label="path (/scene/path)")
    if scene["track"]:
        _, xs, ys, zs = zip(*scene["track"])
        ax.plot(xs, ys, zs, color="tab:blue", lw=1.0, label="vehicle track (/vehicle/pose)")
        ax.scatter([xs[-1]], [ys[-1]], [zs[-1]], color="tab:orange", s=40, label="vehicle, last pose")
    if scene["targets"]:
        step = max(len(scene["targets"]) // TARGETS, 1)
        xs, ys, zs = zip(*scene["targets"][::step])
        ax.scatter(xs, ys, zs, color="tab:red", s=8, label="virtual target (/scene/target)")
    if scene["wind"]:
        step = max(len(scene["wind"]) // WIND_ARROWS, 1)
        for i, (p, q, length) in enumerate(scene["wind"][::step]):
            dx, dy, dz = _direction(q)
            ax.quiver(p["x"], p["y"], p["z"], dx * length, dy * length, dz * length, color="tab:green", lw=1.2,
                      arrow_length_ratio=0.25, label="wind force (/scene/wind)" if i == 0 else None)
    if scene["track"]:
        spans = [max(c) - min(c) for c in list(zip(*scene["track"]))[1:]]
        ax.set_box_aspect([max(s, 0.5) for s in spans])  # metres alike on every axis
    ax.set_xlabel("x north (m)")
    ax.set_ylabel("y west (m)")
    ax.set_zlabel("z up (m)")
    ax.set_title(title or f"{Path(mcap_path).name}: the 3D scene's topics")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    png_path = Path(png_path)
    png_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png_path, dpi=DPI)
    plt.close(fig)
    return png_path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.recording.picture", description=__doc__.splitlines()[0])
    ap.add_argument("mcap", type=Path)
    ap.add_argument("png", type=Path)
    ap.add_argument("--title")
    args = ap.parse_args(argv)
    print(render(args.mcap, args.png, args.title))
    return 0


if __name__ == "__main__":
    sys.exit(main())
