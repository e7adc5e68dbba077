"""Followers and paths by name: the entry-point groups ``quadpath.followers`` and ``quadpath.paths``.

A reference is one of
* a registered name — quadpath's own followers and paths register through the same entry-point groups
  (``pyproject.toml``) as any installed plugin distribution, so there is one code path for both;
* ``module:attr`` — any importable Follower subclass, or any callable returning a Path.

The special path ``mission`` is not a factory: it is the mission stored in the autopilot, downloaded
over MAVLink by the guidance (``guidance.mission_path``).
"""

from __future__ import annotations

import functools
import importlib
import logging
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from guidance.followers.base import Follower
from guidance.parameters import Param, ParameterError, resolve, schema_of
from guidance.paths.base import Path, RunOut
from quadpath_interfaces.airframe import Airframe
from quadpath_interfaces.flight_record import PathSpec

log = logging.getLogger(__name__)

FOLLOWER_GROUP = "quadpath.followers"
PATH_GROUP = "quadpath.paths"
MISSION = "mission"


class RegistryError(ValueError):
    """A follower or path reference that names nothing usable (CLI: exit status 2)."""


@dataclass(frozen=True)
class Entry:
    name: str
    target: str  # "module:attr"
    distribution: str | None


def entries(group: str) -> dict[str, Entry]:
    """Every name registered in ``group``, by any installed distribution (sorted by name).  Read once
    per process: a scan of every installed distribution's metadata costs ~25 ms, and a flight asks
    seven times; a plugin installed meanwhile is seen by the next process, or here after ``rescan()``."""
    return dict(_registered(group))


@functools.cache
def _registered(group: str) -> tuple[tuple[str, Entry], ...]:
    found: dict[str, Entry] = {}
    for ep in entry_points(group=group):
        dist = getattr(getattr(ep, "dist", None), "name", None)
        entry = Entry(ep.name, ep.value, dist)
        if ep.name in found and found[ep.name].target != ep.value:
            log.warning("%s %r is registered twice (%s, %s): the first one is used", group, ep.name,
                        found[ep.name].distribution, dist)
            continue
        found.setdefault(ep.name, entry)
    return tuple(sorted(found.items()))


def rescan() -> None:
    """Forget what ``entries`` read: the next call scans the installed distributions again."""
    _registered.cache_clear()


def _load(ref: str, group: str, what: str):
    if ":" in ref:
        module_name, _, attr = ref.partition(":")
    else:
        known = entries(group)
        if ref not in known:
            names = ", ".join(known) or "none installed"
            raise RegistryError(f"unknown {what} {ref!r} (registered: {names}; or give module:attr)")
        module_name, _, attr = known[ref].target.partition(":")
    try:
        obj = importlib.import_module(module_name)
    except ImportError as exc:
        raise RegistryError(f"{what} {ref!r}: cannot import {module_name!r} ({exc})") from None
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise RegistryError(f"{what} {ref!r}: {module_name!r} has no {attr!r}") from None
    return obj


# --- followers ------------------------------------------------------------------------------------
def follower_class(ref: str) -> type[Follower]:
    cls = _load(ref, FOLLOWER_GROUP, "follower")
    if not (isinstance(cls, type) and issubclass(cls, Follower)):
        raise RegistryError(f"follower {ref!r} is {cls!r}, not a subclass of guidance.api.Follower")
    return cls


def follower_schema(ref: str) -> tuple[Param, ...]:
    return follower_class(ref).schema()


def make_follower(ref: str, path: Path, params: Mapping[str, Any] | None = None,
                  airframe: Airframe | None = None) -> Follower:
    """The follower ``ref`` on ``path`` with ``params`` (checked against its declaration)."""
    return follower_class(ref)(path, params, airframe)


# --- paths ----------------------------------------------------------------------------------------
def path_factory(ref: str) -> Callable[..., Path]:
    if ref == MISSION:
        raise RegistryError("the mission path is downloaded from the autopilot: it has no factory")
    factory = _load(ref, PATH_GROUP, "path")
    if not callable(factory):
        raise RegistryError(f"path {ref!r} is {factory!r}, not a callable returning a guidance.api.Path")
    return factory


def path_schema(ref: str) -> tuple[Param, ...]:
    return schema_of(path_factory(ref))


def build_path(ref: str, params: Mapping[str, Any] | None = None) -> Path:
    """The path ``ref`` built from ``params`` (checked against its declaration or signature)."""
    factory = path_factory(ref)
    values = resolve(schema_of(factory), params, f"path {ref}")
    try:
        path = factory(**values)
    except (ValueError, TypeError) as exc:
        raise ParameterError(f"path {ref}: {exc}") from None
    if not isinstance(path, Path):
        raise RegistryError(f"path {ref!r} returned {type(path).__name__}, not a guidance.api.Path")
    if not isinstance(factory, type) or not path.params:
        path.params = dict(values)  # a function's spec is its own parameters: what rebuilds the path
    if ref != path.name:
        path.registered_as = ref
    return path


def build_course(spec: PathSpec | dict) -> Path:
    """Exactly the course a flight record names (``Path.spec``)."""
    spec = spec if isinstance(spec, PathSpec) else PathSpec.from_dict(spec)
    path = build_path(spec.name, spec.params)
    if spec.gamma_end is not None and path.periodic and spec.gamma_end != path.gamma_end:
        path = path.with_gamma_end(spec.gamma_end)
    if spec.run_out_m > 0.0:
        path = RunOut(path, spec.run_out_m)
    return path
