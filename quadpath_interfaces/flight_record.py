"""The flight record: what the guidance measured in one flight (or one campaign run), written as JSON
for the tools, which compute the metrics from it and the simulator's truth log.

``FlightRecord`` is the one schema on both sides: the guidance builds and writes it, the tools read it
back with ``FlightRecord.read`` — no ``.get()`` chains on a loose dictionary.  ``PathSpec`` names the
course the follower flew, so the tools rebuild exactly the same curve (``guidance.registry``).
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from quadpath_interfaces.json_values import json_ready


@dataclass(frozen=True)
class PathSpec:
    """A path by its registered name (or ``module:callable``) and parameters; ``gamma_end`` extends a
    periodic path to the course flown, ``run_out_m`` is the straight run-out added past an open one."""

    name: str
    params: dict[str, Any] = field(default_factory=dict)
    gamma_end: float | None = None
    run_out_m: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "params": dict(self.params), "gamma_end": self.gamma_end,
                "run_out_m": self.run_out_m}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PathSpec:
        if not isinstance(d, dict) or not isinstance(d.get("name"), str):
            raise ValueError(f"not a path specification: {d!r}")
        gamma_end = d.get("gamma_end")
        return cls(d["name"], dict(d.get("params") or {}), None if gamma_end is None else float(gamma_end),
                   float(d.get("run_out_m") or 0.0))


class ComputeTally:
    """The follower's call costs in constant memory: the count, sum and maximum exactly, the median
    and p99 from a histogram of bins ``BIN_RATIO`` wide (to within half a bin, 0.5 %).  A list of
    every call's cost grew the guidance by ~7 MB per simulated hour at 50 Hz (the one-hour soak)."""

    BIN_RATIO = 1.01
    _BINS_PER_E = 1.0 / math.log(BIN_RATIO)

    def __init__(self):
        self.calls = 0
        self.total_ns = 0
        self.max_ns = 0
        self.bins: dict[int, int] = {}  # bin k holds costs in [BIN_RATIO**k, BIN_RATIO**(k+1)) ns

    def add(self, ns: int) -> None:
        self.calls += 1
        self.total_ns += ns
        if ns > self.max_ns:
            self.max_ns = ns
        k = int(math.log(ns) * self._BINS_PER_E) if ns > 1 else 0
        self.bins[k] = self.bins.get(k, 0) + 1

    def quantile_ns(self, rank: int) -> float:
        """The cost of the call of this rank (0 = cheapest) in sorted order: its bin's geometric
        middle, never above the largest cost seen."""
        seen = 0
        for k in sorted(self.bins):
            seen += self.bins[k]
            if seen > rank:
                return min(self.BIN_RATIO ** (k + 0.5), float(self.max_ns))
        return float(self.max_ns)


@dataclass(frozen=True)
class ComputeSummary:
    """The follower's ``update`` cost per call, wall clock (µs)."""

    calls: int = 0
    mean_us: float | None = None
    median_us: float | None = None
    p99_us: float | None = None
    max_us: float | None = None

    @classmethod
    def of(cls, samples_ns: list[int]) -> ComputeSummary:
        ns = sorted(samples_ns)
        if not ns:
            return cls()
        n = len(ns)
        return cls(n, sum(ns) / n / 1e3, ns[n // 2] / 1e3, ns[min(int(n * 0.99), n - 1)] / 1e3, ns[-1] / 1e3)

    @classmethod
    def of_tally(cls, tally: ComputeTally) -> ComputeSummary:
        """The same figures from a ``ComputeTally`` (the same ranks as ``of``; median and p99 to 0.5 %)."""
        n = tally.calls
        if not n:
            return cls()
        return cls(n, tally.total_ns / n / 1e3, tally.quantile_ns(n // 2) / 1e3,
                   tally.quantile_ns(min(int(n * 0.99), n - 1)) / 1e3, tally.max_ns / 1e3)


@dataclass(frozen=True)
class FlightRecord:
    follower: str  # the --follower reference (built-in name, plugin name or module:Class)
    path: str  # the --path reference
    path_spec: PathSpec  # the course flown
    lap_gamma: float  # γ per lap of that course
    rate_hz: float  # follower call rate
    lockstep: bool
    phase: str  # where the flight ended: "done", "failed", ...
    laps: float | None = None  # laps asked for (a campaign run has a duration instead)
    duration_s: float | None = None
    failure: str | None = None  # why it failed, for people: "follow: follower raised ValueError: ..."
    params: dict[str, Any] = field(default_factory=dict)  # the follower's parameters as flown
    variants: dict[str, str] = field(default_factory=dict)  # misprint readings (paper-errata.md)
    events: dict[str, float] = field(default_factory=dict)  # phase -> simulated time it began
    lap_times: list[float] = field(default_factory=list)  # simulated time γ passed each lap
    samples: int = 0
    compute: ComputeSummary = field(default_factory=ComputeSummary)
    gamma_final: float | None = None
    follower_output: str | None = None  # guidance.api.FollowerOutput value
    tick_costs: dict[str, Any] = field(default_factory=dict)  # the guidance's wall time by activity (TickCosts)

    @property
    def follow_started(self) -> float | None:
        """Simulated time the follower took over (None if it never did)."""
        return self.events.get("follow")

    @property
    def ok(self) -> bool:
        return self.failure is None

    # --- JSON -----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["path_spec"] = self.path_spec.to_dict()
        out["params"] = {k: v for k, v in self.params.items() if _plain(v)}
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FlightRecord:
        known = {f for f in cls.__dataclass_fields__}
        values = {k: v for k, v in d.items() if k in known}
        values["path_spec"] = PathSpec.from_dict(d["path_spec"])
        values["compute"] = ComputeSummary(**(d.get("compute") or {}))
        return cls(**values)

    def to_json(self) -> str:
        return _json_safe(self.to_dict())

    @classmethod
    def from_json(cls, text: str) -> FlightRecord:
        return cls.from_dict(json.loads(text))

    def write(self, path: str | Path) -> None:
        """Atomically: a campaign waits for the file, so it must appear whole."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(path.suffix + ".tmp")
        tmp.write_text(self.to_json())
        tmp.replace(path)

    @classmethod
    def read(cls, path: str | Path) -> FlightRecord:
        return cls.from_json(Path(path).read_text())


def _plain(value: Any) -> bool:
    if isinstance(value, (int, float, str, bool)) or value is None:
        return True
    return isinstance(value, (list, tuple)) and all(_plain(v) for v in value)


def _json_safe(doc: dict) -> str:
    """JSON with NaN/inf written as null (JSON has no NaN)."""
    return json.dumps(json_ready(doc), indent=2)
