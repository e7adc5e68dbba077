"""How close the vehicles of one world come to one another, and when they touch.

Each vehicle is a sphere of its airframe's arm length (hub centre to motor, the airframe file's
``arm_length_m``) about its centre of mass: two touch when their centres are closer than the sum of
their radii.  There is no contact physics — a touch is an event: the pair, when it began, when it
ended and how close they came.  The simulator feeds the world positions of every HIL step (and logs
each touch); ``quadpath fly`` feeds the same rows back from the truth logs for its metrics, so both
see the same events.  Plain floats: a handful of pairs per 4 ms step.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

log = logging.getLogger(__name__)


@dataclass
class Contact:
    """Two vehicles' spheres overlapping from ``t_s`` until ``until_s`` (None: still at the end)."""

    pair: tuple[str, str]
    t_s: float
    until_s: float | None = None
    min_distance_m: float = math.inf

    def to_dict(self) -> dict:
        return {"pair": list(self.pair), "t_s": self.t_s, "until_s": self.until_s,
                "min_distance_m": self.min_distance_m}


@dataclass
class SeparationMonitor:
    """The minimum distance between any two vehicles so far, and their contacts."""

    names: list[str]
    radii_m: list[float]
    min_separation_m: float = math.inf
    min_separation_t_s: float | None = None
    min_separation_pair: tuple[str, str] | None = None
    contacts: list[Contact] = field(default_factory=list)
    _open: dict = field(default_factory=dict)  # (i, j) -> its Contact while they overlap

    def __post_init__(self) -> None:
        if len(self.names) != len(self.radii_m):
            raise ValueError("one radius per vehicle")
        n = len(self.names)
        self._pairs = [(i, j, self.radii_m[i] + self.radii_m[j]) for i in range(n) for j in range(i + 1, n)]

    def observe(self, t_s: float, positions) -> None:
        """The vehicles' world positions (m, any one Cartesian frame, in ``names`` order) at ``t_s``."""
        for i, j, touch in self._pairs:
            a, b = positions[i], positions[j]
            d = math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
            if d < self.min_separation_m:
                self.min_separation_m, self.min_separation_t_s = d, t_s
                self.min_separation_pair = (self.names[i], self.names[j])
            contact = self._open.get((i, j))
            if d < touch:
                if contact is None:
                    contact = self._open[(i, j)] = Contact((self.names[i], self.names[j]), t_s)
                    self.contacts.append(contact)
                    log.warning("contact: %s and %s are %.3f m apart at t = %.3f s (they touch below %.3f m)",
                                *contact.pair, d, t_s, touch)
                contact.min_distance_m = min(contact.min_distance_m, d)
            elif contact is not None:
                contact.until_s = t_s
                del self._open[(i, j)]
                log.info("contact over: %s and %s %.3f m apart at t = %.3f s", *contact.pair, d, t_s)

    def summary(self) -> dict:
        return {"min_separation_m": self.min_separation_m if self.min_separation_t_s is not None else None,
                "min_separation_t_s": self.min_separation_t_s,
                "min_separation_pair": list(self.min_separation_pair) if self.min_separation_pair else None,
                "contacts": [c.to_dict() for c in self.contacts]}
