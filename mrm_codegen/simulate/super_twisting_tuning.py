"""Tuning of the strong baseline's gains (k1, k2) (docs/baseline.md B4, "Tuning of B4").

The budget: per joint, the total variation of the torque command per second (``checks.u_total_variation_Nm_per_s``
of :func:`mrm_codegen.simulate.metrics.joint_metrics`, from the same 1 kHz log as the table) may not exceed the
proposed method's on the same run (duration, seed). The objective: the smallest mean |e| (plant truth, the
Table 2 metric) within that budget.

The grid is written in the small-signal rates of the law, so that it does not depend on the motor's units: inside
the boundary layer u_st = −(k1/√φ_st) l − (k2/φ_st) ∫l, and with l̇ = B u + … (the reduced error system of (25))
the proportional rate is a = B k1/√φ_st [1/s] and the integral rate ω_i² = B k2/φ_st [1/s²]. Procedure:

1. the proposed method's run gives the budget TV*_i of each joint;
2. a grid a ∈ :data:`RATE_P` × ω_i ∈ :data:`RATE_I` (16 runs; both joints from the same runs, the joints being
   only weakly coupled);
3. per joint, at the proportional rate of its best grid point within the budget, :data:`BISECTIONS` bisections
   in log ω_i between that point and the next larger grid ω_i, keeping the upper half when the midpoint is within
   the budget (on the reference spec mean |e| falls with ω_i and hardly changes with a, while the budget is
   crossed where the integral loop's damping runs out);
4. per joint, the best point within the budget over every run of steps 2–3 is kept; if no run is within the
   budget, the one with the smallest total variation is kept and ``within_budget`` is False;
5. one run with the chosen gains records the achieved total variation and mean |e| (the joints' gains now
   come from different runs, so the achieved value can differ slightly from the run it was chosen from).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

from mrm_codegen.progress import stage
from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate.runs import run_many, run_scenario
from mrm_codegen.simulate.scenario import ParamEdit, make_scenario, timing
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.baseline import ST_BOUNDARY_LAYER

#: proportional rates a = B k1/√φ_st [1/s] of the grid
RATE_P = (250.0, 500.0, 1000.0, 2000.0)
#: integral rates ω_i = √(B k2/φ_st) [rad/s] of the grid
RATE_I = (250.0, 354.0, 500.0, 707.0)
BISECTIONS = 4
LOG_EVERY = 4  # the simulate log's rate: the budget is measured as the table measures it


@dataclass(frozen=True)
class Point:
    """One tuning run: the gains of every joint and what they gave."""

    k1: tuple[float, ...]
    k2: tuple[float, ...]
    tv: tuple[float, ...]  # u total variation per second [Nm/s]
    mean_abs_e: tuple[float, ...]  # [rad], plant truth

    def record(self) -> dict:
        return {"k1": list(self.k1), "k2": list(self.k2), "u_total_variation_Nm_per_s": list(self.tv),
                "mean_abs_e_rad": list(self.mean_abs_e)}


@dataclass(frozen=True)
class SuperTwistingTuning:
    gains: tuple[float, ...]  # k1, k2 of joint 1, then of joint 2, … (make_scenario's baseline_gains)
    target_tv: tuple[float, ...]  # the budget: the proposed method's u total variation [Nm/s]
    proposed_mean_abs_e: tuple[float, ...]
    within_budget: tuple[bool, ...]  # the chosen point was within the budget in the run it was chosen from
    chosen_from: tuple[int, ...]  # per joint, the index in ``points`` of the chosen run
    points: tuple[Point, ...]  # every run of steps 2-3, in order
    final: Point  # step 5
    runs: int  # every run, the proposed one included
    phi: float

    def record(self) -> dict:
        """The settings block of metrics.json."""
        return {"budget": "per joint, u total variation per second <= the proposed method's on the same run",
                "objective": "smallest mean |e| (plant truth)", "phi_st_rad_s": self.phi,
                "grid_rate_p_per_s": list(RATE_P), "grid_rate_i_rad_s": list(RATE_I), "bisections": BISECTIONS,
                "target_u_total_variation_Nm_per_s": list(self.target_tv),
                "k1": [self.gains[2 * i] for i in range(len(self.target_tv))],
                "k2": [self.gains[2 * i + 1] for i in range(len(self.target_tv))],
                "achieved_u_total_variation_Nm_per_s": list(self.final.tv),
                "achieved_mean_abs_e_rad": list(self.final.mean_abs_e), "within_budget": list(self.within_budget),
                "chosen_from_run": list(self.chosen_from), "runs": [p.record() for p in self.points],
                "tuning_runs": self.runs}


def gains_of_rates(B: float, a: float, omega_i: float, phi: float = ST_BOUNDARY_LAYER) -> tuple[float, float]:
    """(k1, k2) of the rates a = B k1/√φ, ω_i² = B k2/φ (module docstring)."""
    return a * math.sqrt(phi) / B, omega_i * omega_i * phi / B


def _points(spec: Spec, duration: float | None, seed: int | None, gains: list[tuple[list[float], list[float]]],
            progress: Callable[[int], None], edit_params: ParamEdit | None) -> list[Point]:
    scens = [make_scenario(spec, "super_twisting", duration, (), seed,
                           tuple(float(v) for pair in zip(k1, k2, strict=True) for v in pair), edit_params=edit_params)
             for k1, k2 in gains]
    out = []
    for (k1, k2), lg in zip(gains, run_many(scens, "c", LOG_EVERY, progress=progress), strict=True):
        res, checks = mx.joint_metrics(lg)
        out.append(Point(tuple(k1), tuple(k2), tuple(checks["u_total_variation_Nm_per_s"]),
                         tuple(res[f"joint{j + 1}"]["mean_abs_e"] for j in range(len(k1)))))
    return out


def best(points: list[Point], target: list[float], j: int) -> tuple[int, bool]:
    """Joint ``j``: (index of the best run within the budget, True), or (index of the smallest TV, False)."""
    ok = [k for k, p in enumerate(points) if p.tv[j] <= target[j] and math.isfinite(p.mean_abs_e[j])]
    if ok:
        return min(ok, key=lambda k: points[k].mean_abs_e[j]), True
    return min(range(len(points)), key=lambda k: points[k].tv[j]), False


@cache
def tune_super_twisting(spec: Spec, duration: float | None = None, seed: int | None = None, quiet: bool = True, *,
                        edit_params: ParamEdit | None = None) -> SuperTwistingTuning:
    """The procedure of the module docstring; ``edit_params`` as in :func:`tune_baseline
    <mrm_codegen.simulate.baseline_tuning.tune_baseline>` (hashable, applied to every run)."""
    n, K = spec.n, timing(spec, duration)[3]
    B = [1.0 / (spec.model.motor_inertia[i] * spec.model.gear[i]) for i in range(n)]
    total = (2 + len(RATE_P) * len(RATE_I) + BISECTIONS) * K
    with stage("super-twisting tuning", total, quiet, unit="sample") as bar:
        prop = run_scenario(make_scenario(spec, "proposed", duration, (), seed, edit_params=edit_params), "c",
                            LOG_EVERY, bar.update)
        res, checks = mx.joint_metrics(prop)
        target = list(checks["u_total_variation_Nm_per_s"])
        grid = [(a, w) for w in RATE_I for a in RATE_P]
        runs = [tuple(zip(*(gains_of_rates(B[i], a, w) for i in range(n)), strict=True)) for a, w in grid]
        points = _points(spec, duration, seed, [(list(k1), list(k2)) for k1, k2 in runs], bar.update, edit_params)
        # step 3: bracket [ω_lo, ω_hi] per joint at its best grid point's proportional rate
        lo, hi, a = [], [], []
        for j in range(n):
            aj, w = grid[best(points, target, j)[0]]
            up = [x for x in RATE_I if x > w]
            lo.append(w)
            hi.append(up[0] if up else w)
            a.append(aj)
        for _ in range(BISECTIONS):
            mid = [math.sqrt(lo[j] * hi[j]) for j in range(n)]
            kk = [gains_of_rates(B[j], a[j], mid[j]) for j in range(n)]
            (p,) = _points(spec, duration, seed, [([k[0] for k in kk], [k[1] for k in kk])], bar.update, edit_params)
            points.append(p)
            for j in range(n):
                if p.tv[j] <= target[j]:
                    lo[j] = mid[j]
                else:
                    hi[j] = mid[j]
        chosen = [best(points, target, j) for j in range(n)]
        k1 = [points[k].k1[j] for j, (k, _) in enumerate(chosen)]
        k2 = [points[k].k2[j] for j, (k, _) in enumerate(chosen)]
        (final,) = _points(spec, duration, seed, [(k1, k2)], bar.update, edit_params)
    gains = tuple(float(v) for pair in zip(k1, k2, strict=True) for v in pair)
    return SuperTwistingTuning(gains, tuple(target), tuple(res[f"joint{j + 1}"]["mean_abs_e"] for j in range(n)),
                               tuple(ok for _, ok in chosen), tuple(k for k, _ in chosen), tuple(points), final,
                               len(points) + 2, ST_BOUNDARY_LAYER)

