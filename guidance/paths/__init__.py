"""Desired paths p_d(γ) in the paper's world frame, one module each behind ``base.Path``; shared by the
followers and the metrics.  They are built by name through ``guidance.registry``."""

from guidance.paths.base import ClosestPoint, Path, RunOut
from guidance.paths.circle import Circle
from guidance.paths.helix import Helix
from guidance.paths.lemniscate import Lemniscate
from guidance.paths.line import Line
from guidance.paths.polyline import Polyline
from guidance.paths.waypoints import Waypoints


def path_from_description(d: dict) -> Path:
    """Rebuild a course from its ``describe()`` (a flight record's ``path_spec``)."""
    from guidance.registry import build_course

    return build_course(d)


__all__ = ["Circle", "ClosestPoint", "Helix", "Lemniscate", "Line", "Path", "Polyline", "RunOut", "Waypoints",
           "path_from_description"]
