"""``mrm-codegen tune``: Optuna's multi-objective search with constraints over the gain space, each candidate
evaluated by :func:`mrm_codegen.tune.task.evaluate` on Dask distributed.

Constraints are the required conditions' margins (one per condition family, ≤ 0 when every condition of the
family is PROVED); objectives are steady max |e| and mean |u| (mean over the runs, minimised) and the
certified margin (maximised). The study lives in ``OUT/study.db`` (SQLite): every result is stored as it
arrives, so an interrupted run resumes — the trials it had in flight are evaluated again, nothing is lost.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

from mrm_codegen import output
from mrm_codegen.errors import UserError
from mrm_codegen.progress import stage
from mrm_codegen.spec.loader import read_document, shipped_spec_path, spec_sha256
from mrm_codegen.tune import engine, front, space, task
from mrm_codegen.validation import load_valid_spec
from mrm_codegen.verify import dependence
from mrm_codegen.verify.dependence import family

#: the record of a tune folder (report.json ``files``); the study is its working file, written in place as
#: each candidate arrives (mrm_codegen/output.py, "Working files")
RECORD = output.RECORDS["tune"]
STUDY = RECORD.working[0]
#: one constraint per family of required conditions a gain acts on, and one for the plant's properties (a fixed
#: vector, as Optuna needs)
FAMILIES: tuple[str, ...] = (*task.gain_conditions(), "plant")
#: objective values of a candidate with no usable run (refused by validation, diverged, no steady window)
PENALTY = (1.0, 1.0e4, -1.0e3)


def constraints(rows: list[dict[str, Any]], refused: bool) -> list[float]:
    """Per family of :data:`FAMILIES`: −(smallest margin) when all its required conditions are PROVED (≤ 0,
    feasible), a positive violation otherwise (−margin of a DISPROVED one, 1 without a margin)."""
    out = []
    for fam in FAMILIES:
        if refused:
            out.append(1.0)
            continue
        vals = []
        for r in rows:
            f = family(r["id"])
            if f != fam and not (fam == "plant" and f not in FAMILIES):
                continue
            m = r["margin"]
            if r["verdict"] == "PROVED":  # the plant properties hold with margin 0 by construction: 0 = feasible
                vals.append(-m if m is not None and fam != "plant" else 0.0)
            else:
                vals.append(max(-m, 1e-6) if m is not None else 1.0)
        out.append(float(max(vals)) if vals else 0.0)
    return out


def objectives(res: dict[str, Any], searched: frozenset[str]) -> tuple[float, float, float]:
    m = res.get("metrics") or {}
    margin, _ = task.search_margin(res.get("conditions", []), searched)
    e, u = m.get("steady_max_abs_e"), m.get("mean_abs_u_mNm")
    if e is None or u is None or m.get("diverged"):
        return PENALTY
    return float(e), float(u), float(margin) if margin is not None and math.isfinite(margin) else PENALTY[2]


def _settings(spec_file: Path, params: list[space.Param], seeds: int, duration: float, rel_tol: float) -> dict:
    """What a study's values mean: a study resumed under other settings is refused (:func:`open_study`). The
    constraint families and the conditions each gain reads (verify's declarations) are part of it, so that a
    study begun by a version that counted other conditions is not continued with mixed constraints and margins."""
    return {"spec_sha256": spec_sha256(spec_file), "space": [[p.key, p.low, p.high] for p in params],
            "seeds": seeds, "duration_s": duration, "rel_tol": rel_tol, "constraint_families": list(FAMILIES),
            "condition_reads": {fam: sorted(names) for fam, names in dependence.reads().items()}}


def open_study(out: Path, settings: dict[str, Any], shown: str) -> Any:
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    # constraints are set on each trial (Trial.set_constraint, read by the constrained TPE of Optuna >= 5)
    sampler = optuna.samplers.TPESampler(seed=0, multivariate=True, n_startup_trials=10)
    study = optuna.create_study(study_name="tune", storage=f"sqlite:///{out / STUDY}", load_if_exists=True,
                                directions=["minimize", "minimize", "maximize"], sampler=sampler)
    old = study.user_attrs.get("settings")
    if old is None:
        study.set_user_attr("settings", settings)
    elif old != settings:
        diff = sorted(k for k in settings if settings[k] != old.get(k))
        raise UserError(f"--out {shown}: holds a study of other settings ({', '.join(diff)} differ); give another "
                        "--out or delete it to start again")
    return study


def _shipped(doc: dict[str, Any], params: list[space.Param]) -> dict[str, float]:
    """The spec's own gains, clipped into the searched box (the first candidate: the price of certification
    is measured against them)."""
    out = {}
    for p in params:
        v = doc["gains"][p.name][p.joint - 1]
        out[p.key] = min(max(float(v), p.low), p.high)
    return out


def run_tune(spec_path: str | None, out_dir: str, budget: int, seeds: int, scheduler: str | None,
             duration: float, quiet: bool = False, rel_tol: float = 1e-10) -> int:
    import optuna

    out = Path(out_dir)
    output.check_out(out, out_dir, RECORD)  # before any work: a folder holding what tune did not write is refused
    task.check_duration(duration)
    engine.check_address(scheduler)
    data, source = read_document(spec_path)
    spec = load_valid_spec(spec_path)
    params = space.gain_space(data.get("tune"), spec.n, source)
    doc = space.document(spec)
    runs = tuple(task.Run(k, k - 1) for k in range(1, seeds + 1))
    dists = {p.key: optuna.distributions.FloatDistribution(p.low, p.high, log=p.log) for p in params}
    spec_file = Path(spec_path) if spec_path is not None else shipped_spec_path()
    settings = _settings(spec_file, params, seeds, duration, rel_tol)
    if spec.urdf_chain is not None:  # a changed URDF is another arm: a stored study must not resume on it
        settings["urdf_sha256"] = spec.urdf_chain.sha256
    kw = {"duration": duration, "rel_tol": rel_tol}
    with engine.dask_client(scheduler) as client:  # a scheduler that does not answer: refused, nothing written
        out.mkdir(parents=True, exist_ok=True)  # the study lives in --out from the first candidate on
        study = open_study(out, settings, out_dir)
        results: dict[int, dict[str, Any]] = {}
        _search(client, study, doc, params, dists, runs, kw, budget, results, quiet)
        best = front.write_outputs(out, out_dir, study, spec, doc, params, settings, output.shown_spec(spec_path),
                                   client, kw)
    if not quiet:
        print(front.summary_line(spec.meta.name, best, out), file=sys.stdout)
    return 0 if best["best"] and best["best"]["spec"] else 1


def _search(client: Any, study: Any, doc: dict[str, Any], params: list[space.Param], dists: dict[str, Any],
            runs: tuple[task.Run, ...], kw: dict[str, Any], budget: int, results: dict[int, dict[str, Any]],
            quiet: bool) -> None:
    import optuna
    from distributed import as_completed

    state = optuna.trial.TrialState
    trials = study.get_trials(deepcopy=False)
    done = sum(t.state == state.COMPLETE for t in trials)
    stale = [t for t in trials if t.state == state.RUNNING]  # in flight when a previous run was interrupted
    if not trials:
        study.enqueue_trial(_shipped(doc, params))
    elif not quiet:  # the same command continues a stored study: say so before any work (docs/tuning.md)
        again = f"; {len(stale)} in flight at the interrupt are evaluated again" if stale else ""
        print(f"resumed: {done} of {budget} candidates done{again} ({STUDY} in the --out folder)",
              file=sys.stdout, flush=True)
    pending: dict[Any, int] = {}
    ac = as_completed()

    def submit(number: int, gains: dict[str, float]) -> None:
        f = client.submit(task.evaluate, doc, gains, runs, pure=False, **kw)
        pending[f] = number
        ac.add(f)

    for t in stale:  # re-evaluated: failed in the study, the same gains queued again
        study.tell(t.number, state=state.FAIL)
        study.enqueue_trial(dict(t.params))
    asked: dict[int, Any] = {}
    slots = 2 * engine.n_slots(client)

    def fill() -> None:
        while len(pending) < slots and done + len(pending) < budget:
            t = study.ask(dists)
            asked[t.number] = t
            submit(t.number, dict(t.params))

    with stage("tune", budget, quiet, unit="candidate") as bar:
        bar.update(min(done, budget))
        fill()
        for f in ac:
            number = pending.pop(f)
            res = f.result()
            f.release()
            results[number] = res
            tell(study, asked.pop(number), res, frozenset(p.name for p in params))
            done += 1
            bar.update(1)
            fill()


def tell(study: Any, trial: Any, res: dict[str, Any], searched: frozenset[str]) -> None:
    """Store one result: the evaluation as user attributes (the report reads them back), then the values."""
    small = {k: res.get(k) for k in ("verdicts", "metrics", "error", "seconds")}
    small["conditions"] = res.get("conditions", [])
    trial.set_user_attr("result", json.loads(json.dumps(small)))
    for fam, value in zip(FAMILIES, constraints(res.get("conditions", []), "error" in res), strict=True):
        trial.set_constraint(fam, value)
    study.tell(trial, list(objectives(res, searched)))
