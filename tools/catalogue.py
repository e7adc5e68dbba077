"""``quadpath list``: every follower and path that ``--follower`` / ``--path`` can name — quadpath's own
and those of installed plugin distributions (entry-point groups ``quadpath.followers`` and
``quadpath.paths``) — with each one's parameters, defaults, ranges and one-line docs."""

from __future__ import annotations

import sys

from guidance.parameters import REQUIRED, Param, schema_of
from guidance.registry import FOLLOWER_GROUP, MISSION, PATH_GROUP, RegistryError, entries, follower_class, path_factory

DOC_WIDTH = 72


def summary(obj) -> str:
    """The first line of the class's docstring, else of its module's, shortened to DOC_WIDTH."""
    for source in (obj, sys.modules.get(getattr(obj, "__module__", ""), None)):
        doc = (getattr(source, "__doc__", None) or "").strip()
        if doc and not doc.startswith("Initialize self"):
            line = doc.splitlines()[0].rstrip(".:")
            return line if len(line) <= DOC_WIDTH else line[:DOC_WIDTH - 1] + "…"
    return ""


def _value(value) -> str:
    if value is REQUIRED:
        return "(required)"
    if isinstance(value, float):
        text = f"{value:.6g}"
    else:
        text = repr(value) if isinstance(value, str) else f"{value}"
    return text if len(text) <= 24 else text[:21] + "..."


def _param_lines(schema: tuple[Param, ...], defaults: dict) -> list[str]:
    out = []
    for p in schema:
        bounds = p.describe_range()
        unit = f" {p.unit}" if p.unit else ""
        doc = p.doc if len(p.doc) <= DOC_WIDTH else p.doc[:DOC_WIDTH - 1] + "…"
        out.append(f"      {p.name:<20} {_value(defaults.get(p.name, p.default)):<24} {bounds + unit:<20} {doc}"
                   .rstrip())
    return out


def catalogue() -> list[str]:
    lines = ["followers (--follower NAME, or module:Class)"]
    for name, entry in entries(FOLLOWER_GROUP).items():
        try:
            cls = follower_class(name)
        except RegistryError as exc:
            lines.append(f"  {name:<24} BROKEN: {exc}")
            continue
        origin = "" if entry.distribution == "quadpath" else f"  [from {entry.distribution}]"
        lines.append(f"  {name:<24} {cls.output.value}, {cls.default_rate_hz:g} Hz — {summary(cls)}{origin}")
        lines += _param_lines(cls.schema(), cls.defaults())
    lines += ["", "paths (--path NAME --path-set KEY=VALUE, or module:callable; paper frame, metres, z up)"]
    for name, entry in entries(PATH_GROUP).items():
        try:
            factory = path_factory(name)
        except RegistryError as exc:
            lines.append(f"  {name:<24} BROKEN: {exc}")
            continue
        origin = "" if entry.distribution == "quadpath" else f"  [from {entry.distribution}]"
        periodic = "periodic" if getattr(factory, "periodic", False) else "open"
        lines.append(f"  {name:<24} {periodic} — {summary(factory)}{origin}")
        lines += _param_lines(schema_of(factory), {})
    lines.append(f"  {MISSION:<24} open — the mission stored in the autopilot (quadpath fly --mission FILE)")
    return lines


def print_catalogue() -> int:
    print("\n".join(catalogue()))
    return 0
