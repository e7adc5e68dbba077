"""The path followers, one module each, behind one interface (``base.Follower``).

``make_follower`` builds one by its command-line name with its parameters from the parameter file
(Table 4 by default): the file's [common] section, then the follower's own section, then overrides."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

try:
    import tomllib
except ModuleNotFoundError:  # pragma: no cover
    import tomli as tomllib

from guidance.followers.base import Follower, FollowerError

PARAMS_FILE = Path(__file__).with_name("table4.toml")

#: command-line name -> (module, class, takes an airframe)
FOLLOWERS = {
    "nlgl": ("guidance.followers.nlgl", "Nlgl", False),
    "carrot": ("guidance.followers.carrot", "CarrotChasing", False),
    "backstepping": ("guidance.followers.backstepping", "Backstepping", True),
    "feedback-linearisation": ("guidance.followers.feedback_linearisation", "FeedbackLinearisation", True),
}


def follower_params(name: str, params_file: str | Path = PARAMS_FILE, overrides: dict | None = None) -> dict[str, Any]:
    with open(params_file, "rb") as fh:
        data = tomllib.load(fh)
    params = dict(data.get("common", {}))
    params.update(data.get(name, {}))
    params.update(overrides or {})
    return params


def follower_class(name: str) -> tuple[type[Follower], bool]:
    if name not in FOLLOWERS:
        raise ValueError(f"unknown follower {name!r} (one of {', '.join(FOLLOWERS)})")
    module, cls, needs_airframe = FOLLOWERS[name]
    return getattr(importlib.import_module(module), cls), needs_airframe


def make_follower(name: str, path, params: dict[str, Any], airframe=None) -> Follower:
    cls, needs_airframe = follower_class(name)
    return cls(path, params, airframe) if needs_airframe else cls(path, params)


__all__ = ["FOLLOWERS", "Follower", "FollowerError", "PARAMS_FILE", "follower_class", "follower_params",
           "make_follower"]
