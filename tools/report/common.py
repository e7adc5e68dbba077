"""What the report's sections share: the followers' order, table cells, rankings, the judgements
the claims are made of, and the timing law that sets Backstepping's pace."""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

from guidance.followers import follower_params
from tools.experiments.base import HELIX_RADIUS_M
from tools.experiments.evidence import LOOKAHEAD_PARAM
from tools.formatting import MISSING, distance, is_number, number
from tools.plots import label

ORDER = ("backstepping", "feedback-linearisation", "nlgl", "carrot")
SHORT = {"backstepping": "BS", "feedback-linearisation": "FL", "nlgl": "NLGL", "carrot": "CC"}  # the text's names
SIMILAR_RATIO = 1.5  # "similar" values: within this factor of each other
VERDICT = {True: "holds", False: "**does not hold**", None: MISSING}
NUMBER_WORDS = {1: "one", 2: "two", 3: "three", 4: "four"}
ORDINALS = {1: "first", 2: "second", 3: "third", 4: "fourth"}


def followers(table: dict) -> list[str]:
    """The table's followers, the paper's order first."""
    return [f for f in ORDER if f in table] + [f for f in table if f not in ORDER]


def short(follower: str) -> str:
    return SHORT.get(follower, follower)


def among(names: tuple[str, ...], table: dict) -> list[str]:
    """Those of ``names`` that ``table`` has, in ``names``' order."""
    return [f for f in names if f in table]


def get(d: dict | None, *keys):
    """``d[k1][k2]...``, or None where a level is missing."""
    for k in keys:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    return d


def pair(ours: dict, paper: dict, key: str, spec: str | None = None) -> str:
    """An "ours / paper" table cell; ``spec`` None formats a distance."""
    def fmt(v):
        return distance(v) if spec is None else number(v, spec)

    return f"{fmt(ours.get(key))} / {fmt(paper.get(key))}"


def figures(lines: list[str], folder: str, names: list[str], captions: dict[str, str]) -> None:
    """Each figure with the caption of the first key its name starts with."""
    for name in names:
        caption = next((c for key, c in captions.items() if name.startswith(key)), name)
        lines += [f"![{caption}]({folder}/{name})", "", f"*{caption}*", ""]


def within(a, b, factor: float) -> bool:
    """Both positive and within ``factor`` of each other."""
    ok = all(is_number(v) and v > 0 for v in (a, b))
    return ok and max(a, b) / min(a, b) < factor


def similar(a, b, factor: float = SIMILAR_RATIO) -> bool | None:
    """Within ``factor`` (the smaller floored at 1e-12), or None when one is unknown."""
    if a is None or b is None:
        return None
    return max(a, b) / max(min(a, b), 1e-12) < factor


def rank(values: dict[str, float | None], low_is_best: bool = True) -> list[str]:
    """The followers with a number, best first."""
    ok = {f: v for f, v in values.items() if is_number(v)}
    return sorted(ok, key=lambda f: ok[f] if low_is_best else -ok[f])


def ranking_text(order: list[str]) -> str:
    return " < ".join(label(f) for f in order) if order else MISSING


def sentence(parts: list[str]) -> str:
    """A paragraph from its sentences."""
    return " ".join(p for p in parts if p)


def pi_fraction(angle_rad: float) -> str:
    """An angle as a fraction of π: π/8, 3π/8."""
    f = Fraction(angle_rad / math.pi).limit_denominator(16)
    top = "π" if f.numerator == 1 else f"{f.numerator}π"
    return top if f.denominator == 1 else f"{top}/{f.denominator}"


def count_word(n: int) -> str:
    return NUMBER_WORDS.get(n, str(n))


def ordinal(n: int) -> str:
    return ORDINALS.get(n, f"{n}th")


def seconds_phrase(s: float) -> str:
    """"second" for 1 s, else "N s": the first second of a run."""
    return "second" if s == 1.0 else f"{s:g} s"


def table4_lookahead() -> str:
    """Table 4's L and δ, "0.59" when they are equal."""
    return " / ".join(f"{v:g}" for v in sorted({follower_params(f)[k] for f, k in LOOKAHEAD_PARAM.items()}))


def run_params(runs: list[dict], follower: str) -> dict:
    """A follower's parameters in a campaign: Table 4's, with its first run's overrides."""
    overrides = next((r.get("params") or {} for r in runs if r.get("follower") == follower), {})
    return {**follower_params(follower), **overrides}


@dataclass(frozen=True)
class TimingLaw:
    """Backstepping's pace (errata 7): with a large k_γ the timing law of eq. (20) locks γ̇ to
    γ̇_d = V_path / A, whatever the vehicle does."""

    radius_m: float  # A, eq. (44)
    v_path_mps: float
    k_gamma: float

    @property
    def lap_s(self) -> float:
        """2πA / V_path."""
        return 2.0 * math.pi * self.radius_m / self.v_path_mps

    def gamma_after(self, duration_s: float) -> float:
        """γ̇_d × duration."""
        return duration_s * self.v_path_mps / self.radius_m


def timing_law(runs: list[dict]) -> TimingLaw:
    """Backstepping's timing law in a campaign: the campaigns' helix and the follower's parameters."""
    params = run_params(runs, "backstepping")
    return TimingLaw(HELIX_RADIUS_M, float(params["v_path_mps"]), float(params["k_gamma"]))
