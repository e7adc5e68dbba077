"""Desired paths p_d(γ) in the paper's world frame, shared by the guidance and the metrics."""

from guidance.paths.base import ClosestPoint, Path
from guidance.paths.helix import Helix
from guidance.paths.polyline import Polyline


def path_from_description(d: dict) -> Path:
    """Rebuild a path from its ``describe()`` dictionary (as the guidance records it)."""
    kind = d.get("kind")
    if kind == "helix":
        return Helix(d["radius"], d["climb_per_rad"], d["z0"], d["gamma_start"], d["gamma_end"])
    if kind == "polyline":
        return Polyline(d["waypoints"], d.get("extension_m", 0.0))
    raise ValueError(f"unknown path kind {kind!r}")


__all__ = ["ClosestPoint", "Helix", "Path", "Polyline", "path_from_description"]
