"""Tuning of the baseline's switching gain k_r (docs/baseline.md B1).

The baseline is put at the paper's torque level: its mean |u| is about 1.12× the proposed method's (the
Table 2 ratio). Per joint, the target is the Table 2 ratio of that joint (95.65/85.27 = 1.122 and
64.72/57.36 = 1.128) times the proposed method's mean |u| on the same run (duration, seed). k_r is
searched on a geometric grid and refined by bisection in log k_r, both joints from the same runs
(the joints are only weakly coupled). If a joint's target is out of reach, the grid value closest to
it is kept and ``matched`` is False.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np
from tqdm import tqdm

from mrm_codegen.progress import stage
from mrm_codegen.simulate.runs import run_many, run_scenario
from mrm_codegen.simulate.scenario import ParamEdit, make_scenario, timing
from mrm_codegen.spec.schema import Spec

#: Table 2 mean |u| [mNm]: (existing, proposed) per joint
TABLE2_U = ((95.65, 85.27), (64.72, 57.36))
GRID = 9
BISECTIONS = 10
K_MIN = 1e-3


def target_ratio(joint: int) -> float:
    ex, pr = TABLE2_U[min(joint, len(TABLE2_U) - 1)]
    return ex / pr


@dataclass(frozen=True)
class Tuning:
    gains: tuple[float, ...]
    target_mean_abs_u: tuple[float, ...]
    achieved_mean_abs_u: tuple[float, ...]
    proposed_mean_abs_u: tuple[float, ...]
    matched: tuple[bool, ...]
    #: per joint (k_lo, k_hi): the final bisection bracket (mean |u| below / above the target)
    bracket: tuple[tuple[float, float], ...]
    runs: int


def _mean_abs_u(spec: Spec, duration: float | None, seed: int | None, gains_list: list[np.ndarray],
                progress: Callable[[int], None] | None = None, edit_params: ParamEdit | None = None) -> np.ndarray:
    scens = [make_scenario(spec, "baseline", duration, (), seed, tuple(float(k) for k in g), edit_params=edit_params)
             for g in gains_list]
    logs = run_many(scens, "c", log_every=4, progress=progress)
    return np.array([np.abs(lg.u).mean(axis=0) for lg in logs])


@cache
def tune_baseline(spec: Spec, duration: float | None = None, seed: int | None = None, quiet: bool = True, *,
                  edit_params: ParamEdit | None = None) -> Tuning:
    """k_r per joint such that the baseline's mean |u| is the Table 2 ratio times the proposed method's.

    mean |u| can jump with k_r (the onset of chattering of the sampled switching term), so the target may
    fall into a gap of the achievable values; the bisection then ends on the jump (bracket narrower than
    0.1 % in k_r) and the side closer to the target is kept. ``quiet=False`` shows a progress bar (on a
    terminal): the tuning's runs take most of ``simulate``'s time. ``edit_params`` edits the parameter
    vectors of every run, the proposed one and the baseline's (:mod:`mrm_codegen.simulate.scenario`); being
    cached, it must be hashable (a function or a frozen dataclass)."""
    K = timing(spec, duration)[3]
    with stage("baseline tuning", (GRID + BISECTIONS + 2) * K, quiet, unit="sample") as bar:
        return _tune(spec, duration, seed, bar, K, edit_params)


def _tune(spec: Spec, duration: float | None, seed: int | None, bar: tqdm, K: int,
          edit_params: ParamEdit | None) -> Tuning:
    n = spec.n
    prop = run_scenario(make_scenario(spec, "proposed", duration, (), seed, edit_params=edit_params), "c",
                        log_every=4, progress=bar.update)
    u_prop = np.abs(prop.u).mean(axis=0)
    target = np.array([target_ratio(i) * u_prop[i] for i in range(n)])
    u_max = np.array(spec.model.u_max)
    grid = np.exp(np.linspace(np.full(n, np.log(K_MIN)), np.log(u_max), GRID))  # (GRID, n)
    f = _mean_abs_u(spec, duration, seed, list(grid), bar.update, edit_params)
    runs = GRID + 1
    lo, hi = grid[0].copy(), grid[-1].copy()
    f_lo, f_hi = f[0].copy(), f[-1].copy()
    matched = np.zeros(n, dtype=bool)
    for i in range(n):
        # the largest grid interval whose ends bracket the target (mean |u| rises with k_r once k_r
        # dominates; below that the run drifts and |u| is not monotonic)
        for g in range(GRID - 2, -1, -1):
            if f[g, i] <= target[i] <= f[g + 1, i]:
                lo[i], hi[i], f_lo[i], f_hi[i], matched[i] = grid[g, i], grid[g + 1, i], f[g, i], f[g + 1, i], True
                break
        if not matched[i]:  # out of reach: keep the grid value closest to the target
            g = int(np.argmin(np.abs(f[:, i] - target[i])))
            lo[i] = hi[i] = grid[g, i]
            f_lo[i] = f_hi[i] = f[g, i]
    if not matched.any():  # no bisection: the bar's total loses those runs
        bar.total -= BISECTIONS * K
        bar.refresh()
    for _ in range(BISECTIONS if matched.any() else 0):
        mid = np.where(matched, np.sqrt(lo * hi), lo)
        fm = _mean_abs_u(spec, duration, seed, [mid], bar.update, edit_params)[0]
        runs += 1
        for i in np.flatnonzero(matched):
            if fm[i] < target[i]:
                lo[i], f_lo[i] = mid[i], fm[i]
            else:
                hi[i], f_hi[i] = mid[i], fm[i]
    k = np.where(np.abs(f_lo - target) <= np.abs(f_hi - target), lo, hi)
    achieved = _mean_abs_u(spec, duration, seed, [k], bar.update, edit_params)[0]
    runs += 1
    return Tuning(tuple(float(x) for x in k), tuple(float(x) for x in target), tuple(float(x) for x in achieved),
                  tuple(float(x) for x in u_prop), tuple(bool(m) for m in matched),
                  tuple((float(a), float(b)) for a, b in zip(lo, hi, strict=True)), runs)
