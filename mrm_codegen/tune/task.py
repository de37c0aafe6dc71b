"""The one evaluation a Dask worker runs: a spec with a gain set, its required conditions (verify's own
evaluation, not a re-implementation) and its closed-loop metrics over collision seeds × plant draws.

:func:`evaluate` is a module-level function of plain arguments (the spec as its TOML document, numbers,
tuples), so it pickles to any worker, and it returns plain JSON-able data. It never raises for a bad
candidate: a gain set the spec validation refuses, or a run that diverges, is a result that says so.
"""

from __future__ import annotations

import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mrm_codegen.errors import UserError
from mrm_codegen.spec.dump import dump_spec
from mrm_codegen.tune import space
from mrm_codegen.verify import dependence

#: the verify groups a candidate needs: every required condition is in these (the trajectory group holds
#: only sampled, non-required conditions, and costs a simulation of its own)
CONDITION_CHECKS: tuple[str, ...] = ("theorem1", "loop", "constants")
#: for a plant draw of a fixed gain set only the plant-dependent exact conditions change (P1, P3)
PLANT_CHECKS: tuple[str, ...] = ("constants",)


@dataclass(frozen=True)
class Run:
    """One closed-loop run: collision seed and plant draw (0: the spec's own plant)."""

    seed: int
    draw: int


def condition_rows(doc: dict[str, Any], checks: tuple[str, ...], rel_tol: float) -> list[dict[str, Any]]:
    """The required conditions of the spec ``doc`` as verify states them (id, verdict, margin, remedy)."""
    from mrm_codegen.verify.runner import verify_spec

    spec = space.build(doc, "candidate")
    with tempfile.TemporaryDirectory(prefix="mrm-tune-") as d:  # verify records the spec file's sha256
        f = Path(d) / "candidate.toml"
        f.write_text(dump_spec(spec), encoding="utf-8")
        result = verify_spec(spec, f, checks=checks, rel_tol=rel_tol, spec_shown="candidate")
    return [{"id": c.id, "verdict": c.verdict.value, "margin": c.to_json()["margin"], "remedy": c.remedy,
             "details": _small(c.details)} for c in result.conditions if c.required]


def _small(details: dict[str, Any]) -> dict[str, Any]:
    """The scalar and short-list details (the bounds behind a margin), not the long arrays."""
    return {k: v for k, v in details.items()
            if isinstance(v, (int, float, str)) or (isinstance(v, list) and len(v) <= 4
                                                    and all(isinstance(x, (int, float)) for x in v))}


def gain_conditions() -> tuple[str, ...]:
    """The families of required conditions some gain or cost weight acts on, as verify declares them
    (:func:`mrm_codegen.verify.dependence.gain_families`: Theorem 1, the sampled-data loop, quantisation, the game
    and (C4)); the others (Properties 1-3) are facts of the plant and its bounds, PROVED or not whatever the
    gains, and P2/P3 hold with margin 0 by construction, so they would pin every candidate's margin at 0."""
    return dependence.gain_families()


def search_margin(rows: list[dict[str, Any]], searched: frozenset[str]) -> tuple[float | None, str | None]:
    """(the smallest margin of the required conditions the ``searched`` gains act on, that condition); None when
    one of them has no margin or none is acted on."""
    # only the conditions a searched gain can move: (C4) at the shipped cost holds by 2e-7 whatever the RISE
    # gains, rho's eigenvalue 1 - alpha_e T whatever W_bar; counted, they would pin every candidate's margin
    reads = dependence.reads()
    mine = [r for r in rows if reads.get(dependence.family(r["id"]), frozenset()) & searched]
    if not mine or any(r["margin"] is None for r in mine):
        return None, None
    r = min(mine, key=lambda r: r["margin"])
    return r["margin"], r["id"]


def verdict_summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Certified (every required condition PROVED), the certified margin (the smallest margin of the required
    conditions the gains act on, :func:`gain_conditions`; None if one has none) and the binding condition (a
    required one not PROVED without a margin, else the one with the smallest margin)."""
    if not rows:
        return {"certified": False, "margin": None, "binding": None, "not_proved": []}
    not_proved = [r["id"] for r in rows if r["verdict"] != "PROVED"]
    without = [r for r in rows if r["margin"] is None and r["verdict"] != "PROVED"]
    acted_on = gain_conditions()
    tunable = [r for r in rows if dependence.family(r["id"]) in acted_on] or rows
    with_margin = [r for r in tunable if r["margin"] is not None]
    if not without and not_proved and not any(r["id"] in not_proved for r in with_margin):
        without = [r for r in rows if r["id"] == not_proved[0]]  # a plant property fails: that binds
    if without:
        binding, margin = without[0], None
    else:
        binding = min(with_margin, key=lambda r: r["margin"]) if with_margin else rows[0]
        margin = binding["margin"]
    return {"certified": not not_proved, "margin": margin, "binding": binding["id"],
            "binding_verdict": binding["verdict"], "binding_remedy": binding["remedy"], "not_proved": not_proved}


def check_duration(duration: float) -> None:
    """Refuse a run that ends before the steady window starts (``simulate/metrics.py``, docs/simulation.md):
    every run's steady max |e| — the metric ``tune`` ranks by and ``sweep`` reports — would be undefined.
    Refused rather than replaced by another metric: a ranking on mean |e| of the start-up transient would rank
    something else than ``tune`` says it does."""
    from mrm_codegen.simulate.metrics import STEADY_START_S

    if not duration > STEADY_START_S:
        raise UserError(f"--duration {duration:g} s is not longer than the steady window's start "
                        f"({STEADY_START_S:g} s); the steady max |e| would be undefined (expected --duration > "
                        f"{STEADY_START_S:g})")


def run_metrics(doc: dict[str, Any], duration: float) -> dict[str, Any]:
    """mean |e|, steady max |e| and mean |u| (max over joints) of one run of the proposed controller."""
    from mrm_codegen.simulate import run_closed_loop
    from mrm_codegen.simulate.divergence import SimulationDiverged
    from mrm_codegen.simulate.metrics import joint_metrics

    spec = space.build(doc, "candidate")
    try:
        log = run_closed_loop(spec, method="proposed", duration=duration, controller_impl="c")
    except SimulationDiverged as exc:
        return {"diverged": exc.divergence.line()}
    per_joint, _ = joint_metrics(log)
    def worst(key: str) -> float | None:
        vals = [m[key] for m in per_joint.values()]
        return None if any(v is None or not math.isfinite(v) for v in vals) else float(max(vals))
    return {"mean_abs_e": worst("mean_abs_e"), "steady_max_abs_e": worst("steady_max_abs_e"),
            "mean_abs_u_mNm": worst("mean_abs_u_mNm"), "per_joint": per_joint}


def evaluate(doc: dict[str, Any], gains: dict[str, float], runs: tuple[Run, ...], *, duration: float,
             checks: tuple[str, ...] = CONDITION_CHECKS, vary: tuple[space.Vary, ...] = (),
             rel_tol: float = 1e-10) -> dict[str, Any]:
    """The verdicts of ``checks`` for ``doc`` with ``gains`` (on the spec's own plant) and the metrics of each
    run in ``runs``; their aggregate (mean over runs of each metric, and the worst run)."""
    t0 = time.perf_counter()
    cand = space.with_gains(doc, gains)
    out: dict[str, Any] = {"gains": dict(gains)}
    try:
        rows = condition_rows(cand, checks, rel_tol) if checks else []
    except UserError as exc:  # the spec validation refuses this gain set: that is its verdict
        out.update(error=str(exc), conditions=[], verdicts={"certified": False, "margin": None,
                                                           "binding": "spec validation", "not_proved": []},
                   runs=[], metrics=None, seconds=time.perf_counter() - t0)
        return out
    out["conditions"] = rows
    out["verdicts"] = verdict_summary(rows)
    results = []
    for r in runs:
        m = run_metrics(space.plant_draw(cand, r.draw, r.seed, vary), duration)
        results.append({"seed": r.seed, "draw": r.draw, **m})
    out["runs"] = results
    out["metrics"] = aggregate(results)
    out["seconds"] = time.perf_counter() - t0
    return out


METRICS = ("mean_abs_e", "steady_max_abs_e", "mean_abs_u_mNm")


def aggregate(results: list[dict[str, Any]]) -> dict[str, Any] | None:
    """Mean over the runs of each metric (None when a run diverged or has no steady window)."""
    if not results:
        return None
    agg: dict[str, Any] = {"diverged": sum("diverged" in r for r in results)}
    for k in METRICS:
        vals = [r.get(k) for r in results]
        agg[k] = None if any(v is None for v in vals) else float(np.mean(vals))
        agg[f"worst_{k}"] = None if any(v is None for v in vals) else float(np.max(vals))
    return agg
