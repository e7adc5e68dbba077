"""The path followers, one module each, behind one interface (``base.Follower``).

They are found by name through ``guidance.registry`` (entry-point group ``quadpath.followers``), the
survey's four and any installed plugin alike.  ``follower_params`` and ``make_follower`` are the
short forms used by the campaigns and the tests."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from guidance.followers.base import Follower, FollowerError, FollowerOutput, FollowerStatus
from guidance.followers.table4 import PARAMS_FILE
from guidance.parameters import read_params_file

#: the survey's four followers (Algorithms 1-4), the ones its experiments compare
FOLLOWERS = ("nlgl", "carrot", "backstepping", "feedback-linearisation")


def follower_params(name: str, params_file: str | Path | None = None, overrides: dict | None = None) -> dict[str, Any]:
    """Every parameter of follower ``name``: its defaults, then ``params_file``, then ``overrides``
    (checked: an unknown key or a bad value raises)."""
    from guidance.registry import follower_class

    cls = follower_class(name)
    given = read_params_file(params_file, cls.name) if params_file is not None else {}
    given.update(overrides or {})
    return cls.resolve_params(given)


def make_follower(name: str, path, params: dict[str, Any] | None = None, airframe=None) -> Follower:
    from guidance.registry import make_follower as make

    return make(name, path, params, airframe)


__all__ = ["FOLLOWERS", "Follower", "FollowerError", "FollowerOutput", "FollowerStatus", "PARAMS_FILE",
           "follower_params", "make_follower"]
