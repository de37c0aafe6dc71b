"""The degraded mode of the generated flat API: the torque command while the step reports an error status.

The rule (stated in the generated header, docs/faults.md "The degraded mode of the flat API"): after m
consecutive non-OK periods, with u_last the torque of the last OK step, u_hold the holding torque (a
low-pass of the load term tau_F_hat / gear of (32) over the OK steps, :func:`holding_update`; u_safe when the
filter is off, F = 0) and u_safe the safe torque,

    m <= K:                          u = u_last                                          hold
    K < m < K + Rh:                  u = u_last + (u_hold - u_last) (m - K) / Rh         ramp to the holding torque
    K + Rh <= m <= K + Rh + H:       u = u_hold                                          hold the holding torque
    K + Rh + H < m < K + Rh + H + R: u = u_hold + (u_safe - u_hold) (m - K - Rh - H) / R  ramp to the safe torque
    m >= K + Rh + H + R:             u = u_safe                                          safe state

each ramp kept between its two end points (:func:`between`: rounding cannot leave the interval, so
|u| <= max(|u_last|, |u_hold|, |u_safe|) <= u_max exactly). With F = 0 the holding torque is u_safe; with
also Rh = R and H = 0 the rule is the one before the holding torque (a ramp to u_safe after K periods).

On every OK step u_last = u and, with F >= 1, u_hold <- u_hold + (s - u_hold) / F, kept between u_hold and
s, where s = tau_F_hat / gear of that step clamped to [-u_max, u_max] (:func:`holding_sample`): the load term
of (32), the torque that holds the motor at rest against the transmitted joint torque (gravity, at
standstill; static friction holds the rest); a non-finite u_hold (a memory fault) restarts from s. Why not a
low-pass of u itself: under tracking u also carries the compensation of the kinetic friction, and held
open-loop on the Stribeck branch of (16) it drives the joint away (docs/faults.md, measured).

The controller state is held (``mrm_aci_step`` already leaves it unchanged on an error).
At the first valid sample after such a run the elements ``resume_state`` (the velocity and l-dot
differences' memory) are re-seeded from init at that sample, everything learned or integrated is kept:
otherwise the position change over the m + 1 periods of the gap is differenced as one period. The C text
is in ``c/templates/library.*.in``; :func:`degraded_torque` and :func:`holding_update` are the same rule in
Python, the oracle of the tests: on values of one floating-point type (Python floats, or ``numpy.float32``)
they do the C's operations in the C's order. The numbers come from the spec's ``[degraded]`` table
(``pipeline/inputs.py`` ``degraded_rule``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class DegradedRule:
    """K (``hold_periods``), R (``ramp_periods``, >= 1), u_safe per joint [Nm], H (``holding_periods``), F
    (``holding_filter_periods``: the time constant of the holding-torque filter in periods, 0 = off), the
    state elements the first OK step after a run of errors re-seeds from init (the sample memory of the
    differences), and per joint where the holding torque's sample comes from: (index of tau_F_hat in the
    step output [u, diag], index of gear in params, index of u_max in params)."""

    hold_periods: int
    ramp_periods: int
    safe_torque: tuple[float, ...]
    resume_state: tuple[int, ...] = ()
    holding_periods: int = 0
    holding_filter_periods: int = 0
    holding_ramp_periods: int | None = None  # None: R
    holding_source: tuple[tuple[int, int, int], ...] = ()

    def __post_init__(self) -> None:
        if self.holding_ramp_periods is None:
            object.__setattr__(self, "holding_ramp_periods", self.ramp_periods)
        if self.hold_periods < 0 or self.ramp_periods < 1 or self.holding_ramp_periods < 1:
            raise ValueError(f"degraded rule: hold_periods = {self.hold_periods} must be >= 0, ramp_periods = "
                             f"{self.ramp_periods} and holding_ramp_periods = {self.holding_ramp_periods} >= 1")
        if self.holding_periods < 0 or self.holding_filter_periods < 0:
            raise ValueError(f"degraded rule: holding_periods = {self.holding_periods} and holding_filter_periods = "
                             f"{self.holding_filter_periods} must be >= 0")

    @property
    def end(self) -> int:
        """K + Rh + H + R: the first m of the safe state (the counter saturates there)."""
        return self.hold_periods + self.holding_ramp_periods + self.holding_periods + self.ramp_periods


def between(x: Any, a: Any, b: Any) -> Any:
    """x clamped into the closed interval between a and b (the C's ``between``)."""
    lo, hi = (a, b) if a < b else (b, a)
    return lo if x < lo else (hi if x > hi else x)


def _ramp(a: Any, b: Any, k: int, R: int) -> Any:
    t = type(a)
    return between(a + (b - a) * (t(k) / t(R)), a, b)


def degraded_torque(m: int, u_last: Sequence[Any], rule: DegradedRule,
                    u_hold: Sequence[Any] | None = None) -> list[Any]:
    """The torque after ``m`` >= 1 consecutive non-OK periods (the rule above); ``u_hold`` is the holding
    torque of the last OK step (unused with F = 0: the holding torque is u_safe)."""
    K, Rh, H, R = rule.hold_periods, rule.holding_ramp_periods, rule.holding_periods, rule.ramp_periods
    out = []
    for i, last in enumerate(u_last):
        t = type(last)
        safe = t(rule.safe_torque[i])
        if rule.holding_filter_periods > 0:
            if u_hold is None:
                raise ValueError("degraded rule: the holding-torque filter is on, u_hold is needed")
            hold = t(u_hold[i])
        else:
            hold = safe
        if m <= K:
            out.append(last)
        elif m < K + Rh:
            out.append(_ramp(last, hold, m - K, Rh))
        elif m <= K + Rh + H:
            out.append(hold)
        elif m < K + Rh + H + R:
            out.append(_ramp(hold, safe, m - (K + Rh + H), R))
        else:
            out.append(safe)
    return out


def holding_sample(out: Sequence[Any], params: Sequence[Any], rule: DegradedRule) -> list[Any]:
    """The holding torque of one OK step per joint: tau_F_hat / gear, clamped to [-u_max, u_max]."""
    res = []
    for k_tau, k_gear, k_umax in rule.holding_source:
        b = params[k_umax]
        res.append(between(out[k_tau] / params[k_gear], -b, b))
    return res


def holding_update(u_hold: Sequence[Any], out: Sequence[Any], params: Sequence[Any], rule: DegradedRule) -> list[Any]:
    """u_hold after an OK step with output vector ``out`` ([u, diag]) and parameters ``params``: the
    first-order low-pass with time constant F periods of :func:`holding_sample` (unchanged with F = 0); a
    non-finite u_hold restarts from the sample."""
    F = rule.holding_filter_periods
    if F == 0:
        return list(u_hold)
    res = []
    for h, v in zip(u_hold, holding_sample(out, params, rule), strict=True):
        if not math.isfinite(h):
            h = v
        res.append(between(h + (v - h) / type(h)(F), h, v))
    return res
