"""The degraded mode of the generated flat API: the torque command while the step reports an error status.

The rule (stated in the generated header, docs/reliability.md "Degraded mode"): after m consecutive
non-OK periods, with u_last the torque of the last OK step and u_safe the safe torque,

    m <= K:          u = u_last                                  hold
    K < m < K + R:   u = u_last + (u_safe - u_last) (m - K) / R   linear ramp
    m >= K + R:      u = u_safe                                  safe state

and the controller state is held (``mrm_aci_step`` already leaves it unchanged on an error). At the first
valid sample after such a run the elements ``resume_state`` (the velocity and l-dot differences' memory)
are re-seeded from init at that sample, everything learned or integrated is kept: otherwise the position
change over the m + 1 periods of the gap is differenced as one period. The C text
is in ``c/templates/library.*.in``; :func:`degraded_torque` is the same rule in Python, the oracle of the
tests. The numbers come from the spec's ``[degraded]`` table (``pipeline/inputs.py`` ``degraded_rule``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class DegradedRule:
    """K (``hold_periods``), R (``ramp_periods``, >= 1), u_safe per joint [Nm], and the state elements the
    first OK step after a run of errors re-seeds from init (the sample memory of the differences)."""

    hold_periods: int
    ramp_periods: int
    safe_torque: tuple[float, ...]
    resume_state: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if self.hold_periods < 0 or self.ramp_periods < 1:
            raise ValueError(f"degraded rule: hold_periods = {self.hold_periods} must be >= 0 and ramp_periods = "
                             f"{self.ramp_periods} >= 1")


def degraded_torque(m: int, u_last: Sequence[float], rule: DegradedRule) -> list[float]:
    """The torque after ``m`` >= 1 consecutive non-OK periods (the rule above)."""
    K, R = rule.hold_periods, rule.ramp_periods
    if m <= K:
        return [float(u) for u in u_last]
    if m >= K + R:
        return [float(s) for s in rule.safe_torque]
    frac = (m - K) / R
    return [u + (s - u) * frac for u, s in zip(u_last, rule.safe_torque, strict=True)]
