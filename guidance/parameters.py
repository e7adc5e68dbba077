"""Declared parameters of followers and paths: names, defaults, units, bounds and one-line docs.

Every follower and path says what it accepts (a ``parameters`` tuple of ``Param``); what a user gives
is checked against that declaration before anything flies.  An unknown key is refused with the key
and the accepted ones (a typo such as ``lookahed_m`` must not silently fly the default), and a value
of the wrong type or out of range gets one clear line.  A callable without a declaration (a user's
``make_path(size=3.0)``) is declared from its signature: each keyword with a default is a parameter.

Values arrive as TOML values (``--params FILE``) or as text (``--set KEY=VALUE``); ``Param.convert``
turns either into the declared type: float, int, bool, a string among ``choices`` (case-insensitive)
or a list of numbers / of 3-vectors (written as JSON or TOML arrays).
"""

from __future__ import annotations

import inspect
import json
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

try:  # Python 3.11+
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib


class ParameterError(ValueError):
    """A parameter is unknown, missing, of the wrong type or out of range (CLI: exit status 2)."""


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: a parameter whose value comes from a defaults file (the built-ins' Table 4) or from the user
REQUIRED = _Required()

_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off")


@dataclass(frozen=True)
class Param:
    """One parameter.  ``kind`` is inferred from the default when not given: "float", "int", "bool",
    "str" (with ``choices``), "floats" (a list of numbers) or "points" (a list of 3-vectors)."""

    name: str
    default: Any = REQUIRED
    doc: str = ""
    unit: str = ""
    minimum: float | None = None  # inclusive bounds
    maximum: float | None = None
    above: float | None = None  # exclusive lower bound (e.g. a length that must be positive)
    choices: tuple[str, ...] | None = None
    kind: str | None = None

    @property
    def type_name(self) -> str:
        if self.kind is not None:
            return self.kind
        if self.choices is not None:
            return "str"
        d = self.default
        if isinstance(d, bool):
            return "bool"
        if isinstance(d, int):
            return "int"
        if isinstance(d, float) or d is REQUIRED:
            return "float"
        if isinstance(d, str):
            return "str"
        if isinstance(d, (list, tuple)):
            return "points" if d and isinstance(d[0], (list, tuple)) else "floats"
        return "any"

    def convert(self, value: Any, owner: str) -> Any:
        """``value`` (TOML value or text) as this parameter's type, checked against its bounds."""
        where = f"{owner} parameter {self.name!r}"
        kind = self.type_name
        if kind == "float":
            number = _number(value, where)
            self._check_range(number, where)
            return number
        if kind == "int":
            number = _number(value, where)
            if not float(number).is_integer():
                raise ParameterError(f"{where} must be a whole number, not {value!r}")
            self._check_range(number, where)
            return int(number)
        if kind == "bool":
            if isinstance(value, bool):
                return value
            text = str(value).strip().lower()
            if text in _TRUE or text in _FALSE:
                return text in _TRUE
            raise ParameterError(f"{where} must be true or false, not {value!r}")
        if kind == "str":
            text = str(value).strip()
            if self.choices is not None:
                lowered = text.lower()
                if lowered not in self.choices:
                    raise ParameterError(f"{where} must be one of {', '.join(self.choices)}, not {text!r}")
                return lowered
            return text
        if kind in ("floats", "points"):
            items = _sequence(value, where)
            if kind == "floats":
                return [_number(v, where) for v in items]
            points = []
            for item in items:
                coords = _sequence(item, where)
                if len(coords) != 3:
                    raise ParameterError(f"{where}: each point is [x, y, z], not {item!r}")
                points.append([_number(v, where) for v in coords])
            return points
        return value

    def _check_range(self, number: float, where: str) -> None:
        if self.minimum is not None and number < self.minimum:
            raise ParameterError(f"{where} = {number:g} is below its minimum {self.minimum:g}{self._unit()}")
        if self.maximum is not None and number > self.maximum:
            raise ParameterError(f"{where} = {number:g} is above its maximum {self.maximum:g}{self._unit()}")
        if self.above is not None and not number > self.above:
            raise ParameterError(f"{where} = {number:g} must be greater than {self.above:g}{self._unit()}")

    def _unit(self) -> str:
        return f" {self.unit}" if self.unit else ""

    def describe_range(self) -> str:
        """'> 0 m', '0..1', 'consistent|printed' — for ``quadpath list``."""
        if self.choices:
            return "|".join(self.choices)
        lo = f"> {self.above:g}" if self.above is not None else (f"≥ {self.minimum:g}" if self.minimum is not None
                                                                  else "")
        hi = f"≤ {self.maximum:g}" if self.maximum is not None else ""
        return ", ".join(part for part in (lo, hi) if part)


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool):
        raise ParameterError(f"{where} is not a number: {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{where} is not a number: {value!r}") from None
    if math.isinf(number):
        raise ParameterError(f"{where} must be finite, not {value!r}")
    return number


def _sequence(value: Any, where: str) -> list:
    if isinstance(value, str):
        try:
            value = json.loads(value)
        except ValueError:
            raise ParameterError(f"{where}: expected a list such as [[0, 0, 3], [5, 0, 3]], not {value!r}") from None
    if not isinstance(value, (list, tuple)):
        raise ParameterError(f"{where}: expected a list, not {value!r}")
    return list(value)


def resolve(schema: Iterable[Param], given: Mapping[str, Any] | None, owner: str,
            defaults: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Every declared parameter's value: ``given``, else ``defaults``, else the declared default.

    Unknown keys in ``given`` are refused, naming the key and the accepted ones."""
    params = {p.name: p for p in schema}
    given = dict(given or {})
    unknown = [key for key in given if key not in params]
    if unknown:
        accepted = ", ".join(params) if params else "none"
        raise ParameterError(f"{owner}: unknown parameter {unknown[0]!r} (accepted: {accepted})")
    out = {}
    for name, p in params.items():
        if name in given:
            value = given[name]
        elif defaults is not None and name in defaults:
            value = defaults[name]
        else:
            value = p.default
        if value is REQUIRED:
            raise ParameterError(f"{owner}: parameter {name!r} has no value (no default, none given)")
        # NaN is a legitimate "not set" for float parameters that document it (e.g. initial_gamma_dot);
        # JSON has no NaN, so a flight record writes it as null, and null reads back as that "not set"
        if value is None and isinstance(p.default, float) and math.isnan(p.default):
            value = p.default
        out[name] = p.convert(value, owner)
    return out


def schema_of(factory: Callable) -> tuple[Param, ...]:
    """A factory's declared ``parameters``, or one made from its signature's keyword defaults."""
    declared = getattr(factory, "parameters", None)
    if declared is not None:
        return tuple(declared)
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):
        return ()
    out = []
    for p in signature.parameters.values():
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) or p.name == "self":
            continue
        default = REQUIRED if p.default is p.empty else p.default
        out.append(Param(p.name, default, kind=None if default is not REQUIRED else "any"))
    return tuple(out)


def parse_assignment(text: str) -> tuple[str, str]:
    """'KEY=VALUE' -> (key, value text)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ParameterError(f"expected KEY=VALUE, not {text!r}")
    return key.strip(), value.strip()


def read_params_file(path: str | Path, section: str | None = None) -> dict[str, Any]:
    """A TOML parameter file: with tables, ``[common]`` then ``[<section>]``; without, its top-level keys.

    A file with tables for other followers only (e.g. the whole Table 4 given to one follower) yields
    the ``[common]`` keys and that follower's table; top-level keys always apply."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except OSError as exc:
        raise ParameterError(f"cannot read the parameter file {path}: {exc.strerror}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML ({exc})") from None
    out = {k: v for k, v in data.items() if not isinstance(v, dict)}
    if section is not None:
        out.update(data.get("common", {}))
        out.update(data.get(section, {}))
    return out
