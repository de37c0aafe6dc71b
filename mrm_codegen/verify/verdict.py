"""Verdicts and the decision rules that produce them.

A verdict means exactly what it says (issue 5):

``PROVED``     exact rational arithmetic, or ball/interval arithmetic over a stated domain, with the
               assumptions listed;
``SAMPLED``    held at N samples of named simulated trajectories: evidence, not proof;
``DISPROVED``  a counterexample or a certified violating margin;
``UNKNOWN``    undecided (an interval comparison straddles the boundary, a certificate failed, the
               data are missing).

Only ``PROVED`` counts as a pass for a required condition. Comparisons are made in the certified
direction only: python-flint's ``a > b`` and ``a <= b`` can both be False for overlapping balls,
so "not proved" never becomes "holds" here.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from fractions import Fraction
from typing import Any

from flint import arb, fmpq


class Verdict(StrEnum):
    PROVED = "PROVED"
    SAMPLED = "SAMPLED"
    DISPROVED = "DISPROVED"
    UNKNOWN = "UNKNOWN"


@dataclass
class Condition:
    """One checked condition of the paper, as written to ``report.json``."""

    id: str
    equations: list[str]
    statement: str
    verdict: Verdict
    method: str
    margin: float | None
    assumptions: list[str]
    required: bool
    joint: int | None = None  #: 1-based joint, or None for a stack-wide condition
    details: dict[str, Any] = field(default_factory=dict)
    remedy: str | None = None  #: what would make it hold (when it does not)

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["verdict"] = self.verdict.value
        d["margin"] = _finite_or_none(self.margin)
        return d


def _finite_or_none(x: float | None) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return float(x)


# --------------------------------------------------------------------------------------------------
# exact rationals: every spec float is taken exactly (a float is a dyadic rational)


def exact(x: float | int | Fraction) -> fmpq:
    """The exact rational value of a float (no decimal rounding: 0.1 is 3602879701896397/2**55)."""
    f = Fraction(x)
    return fmpq(f.numerator, f.denominator)


def fmpq_to_float(q: fmpq) -> float:
    return float(Fraction(int(q.p), int(q.q)))


def decide_exact(lhs: fmpq, rhs: fmpq, op: str) -> Verdict:
    """``lhs op rhs`` for exact rationals: PROVED or DISPROVED, never UNKNOWN."""
    holds = {">": lhs > rhs, ">=": lhs >= rhs, "<": lhs < rhs, "<=": lhs <= rhs}[op]
    return Verdict.PROVED if holds else Verdict.DISPROVED


# --------------------------------------------------------------------------------------------------
# balls: arb enclosures; only the certified direction is used


def decide_ball(lhs: arb, rhs: arb, op: str) -> Verdict:
    """``lhs op rhs`` for enclosures: PROVED when it holds for every value in the balls, DISPROVED when it
    fails for every value, UNKNOWN otherwise (including NaN/unbounded enclosures)."""
    if not (lhs.is_finite() and rhs.is_finite()):
        return Verdict.UNKNOWN
    d = lhs - rhs
    lo, hi = d.lower(), d.upper()
    if op == ">":
        ok, bad = lo > 0, hi <= 0
    elif op == ">=":
        ok, bad = lo >= 0, hi < 0
    elif op == "<":
        ok, bad = hi < 0, lo >= 0
    elif op == "<=":
        ok, bad = hi <= 0, lo > 0
    else:
        raise ValueError(op)
    if ok:
        return Verdict.PROVED
    if bad:
        return Verdict.DISPROVED
    return Verdict.UNKNOWN


def lower(x: arb) -> float:
    """A float ≤ every value of the ball (rounded outward)."""
    return math.nextafter(float(x.lower()), -math.inf)


def upper(x: arb) -> float:
    """A float ≥ every value of the ball (rounded outward)."""
    return math.nextafter(float(x.upper()), math.inf)


def interval(x: arb) -> list[float]:
    return [lower(x), upper(x)]


def relative_margin(lhs: float, rhs: float) -> float:
    """(lhs − rhs)/|rhs| for ``lhs > rhs`` type conditions (≥ 0 holds; 0 is the boundary)."""
    if rhs == 0:
        return math.copysign(math.inf, lhs) if lhs != 0 else 0.0
    return (lhs - rhs) / abs(rhs)


def summarize(conditions: list[Condition]) -> dict[str, Any]:
    counts = {v.value: sum(c.verdict is v for c in conditions) for v in Verdict}
    required = [c for c in conditions if c.required]
    failing = [c.id for c in required if c.verdict is not Verdict.PROVED]
    return {
        "counts": counts,
        "required": len(required),
        "required_proved": len(required) - len(failing),
        "required_not_proved": failing,
        "pass": not failing,
    }
