"""``simulate --seeds N``: every selected run on N collision seeds, and the statistics of :mod:`.statistics`.

The seeds are the spec's ``plant.collisions.seed`` s and the next N − 1 (s, s + 1, …, s + N − 1). The first
seed is the run ``simulate`` always does (its figures, tables and the baseline's k_r tuning); each other seed
re-runs the same scenarios (:func:`.scenario.reseeded`: the same gains, parameters and initial state, another
collision schedule) on both cores, threads over the compiled loop (it releases the GIL), keeping only each
log's metrics. The B1 k_r is tuned once, on the first seed (the tuning seed), and used on every seed: on the
other seeds it is held out (and the tuning's ~21 runs are not repeated N times).

A run is a performance figure on a joint only if it neither diverged nor lost tracking there
(:func:`.report.run_status`); the others are counted per seed (``status``), their values recorded, not
averaged.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

from mrm_codegen.progress import stage
from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate import statistics as st
from mrm_codegen.simulate.divergence import SimulationDiverged
from mrm_codegen.simulate.report import run_status
from mrm_codegen.simulate.runs import run_scenario
from mrm_codegen.simulate.scenario import Scenario, reseeded

#: (source, key) of the values recorded per seed
TRUTH_KEYS = ("mean_abs_e", "mean_abs_edot", "mean_abs_u_mNm", "steady_max_abs_e", "steady_max_abs_edot")
SENSOR_KEYS = ("mean_abs_e", "mean_abs_edot", "steady_max_abs_e", "steady_max_abs_edot")
#: the quantities of the paired comparisons: the Table 2 entries
COMPARED = (("truth", "mean_abs_e"), ("truth", "mean_abs_edot"), ("truth", "mean_abs_u_mNm"),
            ("sensors", "mean_abs_e"), ("sensors", "mean_abs_edot"))
WORKERS = 2
NOT_RUN = "not run"
LOST = "tracking lost"  # :data:`.report.LOST`


def seed_list(first: int, n: int) -> list[int]:
    return [first + k for k in range(n)]


def seed_record(methods: dict[str, Any], measured: dict[str, Any] | None, checks: dict[str, Any] | None,
                n: int) -> dict[str, Any]:
    """One run on one seed: per joint its status (None: a performance figure), the Table 2 values from the
    truth and the sensors, max |e| and the reference amplitude; ``diverged`` when it diverged."""
    joints = [f"joint{j + 1}" for j in range(n)]
    wrapped_m, wrapped_c = {"r": methods}, {"r": checks or {}}
    rec: dict[str, Any] = {"status": {j: run_status(wrapped_m, wrapped_c, "r", j) for j in joints},
                           "diverged": methods.get("diverged")}
    rec["truth"] = {j: {k: (methods.get(j) or {}).get(k) for k in TRUTH_KEYS} for j in joints}
    rec["sensors"] = {j: {k: ((measured or {}).get(j) or {}).get(k) for k in SENSOR_KEYS} for j in joints}
    c = checks or {}
    rec["max_abs_e"] = c.get("max_abs_e")
    rec["reference_amplitude"] = c.get("reference_amplitude")
    return rec


def not_run(n: int) -> dict[str, Any]:
    joints = [f"joint{j + 1}" for j in range(n)]
    return {"status": dict.fromkeys(joints, NOT_RUN), "diverged": None,
            "truth": {j: dict.fromkeys(TRUTH_KEYS) for j in joints},
            "sensors": {j: dict.fromkeys(SENSOR_KEYS) for j in joints}, "max_abs_e": None,
            "reference_amplitude": None}


def run_seeds(scen: dict[str, Scenario], prec: dict[str, str], seeds: list[int], log_every: int, quiet: bool,
              run: Callable[..., Any] = run_scenario) -> dict[str, dict[int, dict[str, Any]]]:
    """``seed_record`` of every scenario of ``scen`` re-run on each of ``seeds``, two at a time (``run``: how one
    scenario is run, :func:`.runs.run_scenario`)."""
    tasks = [(name, seed) for seed in seeds for name in scen]
    total = sum(scen[name].K for name, _ in tasks)

    with stage("seeds", total, quiet, unit="sample") as bar:
        def one(task: tuple[str, int]) -> dict[str, Any]:
            name, seed = task
            s = reseeded(scen[name], seed)
            try:
                log = run(s, "c", log_every, bar.update, prec[name])
            except SimulationDiverged as exc:
                d = exc.divergence
                return seed_record({"diverged": {**d.as_json()}}, None, None, s.spec.n)
            results, checks = mx.joint_metrics(log)
            return seed_record(results, mx.measured_metrics(log), checks, s.spec.n)

        pool = ThreadPoolExecutor(max_workers=WORKERS)
        try:
            futures = [pool.submit(one, task) for task in tasks]
            done = [f.result() for f in futures]
        finally:  # on Ctrl-C / SIGTERM: drop the queued runs, wait only for the two under way
            pool.shutdown(wait=True, cancel_futures=True)
    out: dict[str, dict[int, dict[str, Any]]] = {name: {} for name in scen}
    for (name, seed), rec in zip(tasks, done, strict=True):
        out[name][seed] = rec
    return out


def _valid(rec: dict[str, Any], joint: str) -> bool:
    return rec["status"][joint] is None


#: the "existing methods" (docs/baseline.md B1, B4): the proposed method is compared against each, as Table 2 does
EXISTING = ("baseline", "super_twisting")


def comparisons_of(names: list[str]) -> list[tuple[str, str]]:
    """(method, versus): proposed vs each existing method (B1, B4) as the paper's Table 2, then every other run
    (the ablations B2, B3) vs proposed."""
    if "proposed" not in names:
        return []
    out = [("proposed", m) for m in EXISTING if m in names]
    return out + [(m, "proposed") for m in names if m != "proposed" and m not in EXISTING]


def statistics(names: list[str], seeds: list[int], records: dict[str, list[dict[str, Any]]], n: int,
               tuning_seed: int | None) -> dict[str, Any]:
    """metrics.json ``statistics``: per-seed values, their summaries and the paired comparisons."""
    joints = [f"joint{j + 1}" for j in range(n)]
    per_seed: dict[str, Any] = {}
    summary: dict[str, Any] = {}
    for m in names:
        recs = records[m]
        per_seed[m] = {
            "status": {j: [r["status"][j] for r in recs] for j in joints},
            "diverged": [r["diverged"] for r in recs],
            "max_abs_e": {j: [(r["max_abs_e"] or [None] * n)[k] for r in recs] for k, j in enumerate(joints)},
            **{src: {j: {key: [r[src][j][key] for r in recs] for key in keys} for j in joints}
               for src, keys in (("truth", TRUTH_KEYS), ("sensors", SENSOR_KEYS))},
        }
        summary[m] = {}
        for j in joints:
            status = per_seed[m]["status"][j]
            summary[m][j] = {
                "n_valid": sum(s is None for s in status), "n_tracking_lost": status.count("tracking lost"),
                "n_diverged": status.count("diverged"), "n_not_run": status.count(NOT_RUN),
                **{src: {key: st.t_interval([r[src][j][key] for r in recs if _valid(r, j)]) for key in keys}
                   for src, keys in (("truth", TRUTH_KEYS), ("sensors", SENSOR_KEYS))},
            }
    comparisons = []
    for m, ref in comparisons_of(names):
        for j in joints:
            for src, key in COMPARED:
                pairs = [(a, b) for a, b in zip(records[m], records[ref], strict=True) if _valid(a, j) and _valid(b, j)]
                ok = [_valid(a, j) and _valid(b, j) for a, b in zip(records[m], records[ref], strict=True)]
                x = [a[src][j][key] if good else None for a, good in zip(records[m], ok, strict=True)]
                y = [b[src][j][key] if good else None for b, good in zip(records[ref], ok, strict=True)]
                comparisons.append({"method": m, "versus": ref, "joint": j, "source": src, "key": key,
                                    "n_pairs_valid": len(pairs), **st.relative_change(x, y)})
    for c, p in zip(comparisons, st.holm([c["wilcoxon_p"] for c in comparisons]), strict=True):
        c["holm_p"] = p
        c["significant"] = None if p is None else bool(p < st.ALPHA)
    return {
        "seeds": seeds, "tuning_seed": tuning_seed, "figures_seed": seeds[0],
        "seed_rule": "the spec's plant.collisions.seed and the next N - 1",
        "baseline_tuning": "k_r tuned once on the tuning seed (the first), used on every seed",
        "interval": f"two-sided {CONF_PCT} % Student t interval of the mean over the seeds on which the run is "
                    "valid (it neither diverged nor lost tracking on that joint)",
        "relative_change": "per seed (x - y) / y, paired by seed, over the seeds on which both runs are valid; "
                           "mean and its Student t interval",
        "test": "Wilcoxon signed-rank, two-sided, of the per-seed differences x - y (scipy.stats.wilcoxon): exact "
                f"when n <= {st.EXACT_MAX_N} without zero or tied differences, else the normal approximation",
        "alpha": st.ALPHA,
        "multiplicity": f"Holm over the {sum(c['wilcoxon_p'] is not None for c in comparisons)} tests of "
                        "'comparisons' (family-wise alpha); 'significant' uses the Holm-adjusted p",
        "per_seed": per_seed, "summary": summary, "comparisons": comparisons,
    }


CONF_PCT = round(100 * st.CONFIDENCE)


def _joint_losses(rec: dict[str, Any]) -> str:
    parts = []
    for k, status in enumerate(rec["status"].values()):
        if status == "tracking lost":
            parts.append(f"joint {k + 1}: max |e| {rec['max_abs_e'][k]:.3g} rad > reference amplitude "
                         f"{rec['reference_amplitude'][k]:.3g} rad")
    return "; ".join(parts)


def _seeds_text(seeds: list[int], total: int) -> str:
    return f"on all {total} seeds" if len(seeds) == total else (
        f"on {len(seeds)} of {total} seeds ({', '.join(str(s) for s in seeds)})")


def problem_lines(names: list[str], seeds: list[int], records: dict[str, list[dict[str, Any]]]) -> list[str]:
    """The stderr lines (without the ``mrm-codegen: simulate:`` prefix) of the runs that lost tracking on
    a seed, one per method, and of those that diverged on a seed after the first (the first seed's
    divergence has its own line)."""
    lines = []
    for m in names:
        recs = records[m]
        lost = [k for k, r in enumerate(recs) if "tracking lost" in r["status"].values()]
        if lost:
            k = lost[0]
            where = "" if len(seeds) == 1 else f" {_seeds_text([seeds[i] for i in lost], len(seeds))}"
            first = "" if len(seeds) == 1 else f"seed {seeds[k]}: "
            lines.append(f"{m} lost tracking{where} ({first}{_joint_losses(recs[k])})")
        div = [k for k, r in enumerate(recs) if k > 0 and r["diverged"]]
        if div:
            d = recs[div[0]]["diverged"]
            t = d.get("t_s")
            joint = f"joint {d['joint']}" if d.get("joint") is not None else "joint not located"
            when = f"at t = {t:.6g} s" if isinstance(t, float) and math.isfinite(t) else "at an unknown time"
            lines.append(f"{m} diverged on {len(div)} of the {len(seeds) - 1} seeds after the first "
                         f"({', '.join(str(seeds[i]) for i in div)}; seed {seeds[div[0]]}: {when}, {joint}, "
                         f"{d.get('reason')})")
    return lines
