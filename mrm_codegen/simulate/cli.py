"""``mrm-codegen simulate``: the reference simulation of the paper's experiment (issue 4).

Runs the chosen methods through the compiled loop (each also collision-free, for the Fig. 5 analogue and
the recovery band), and writes, atomically (temporary folder, then one rename): ``metrics.json``,
``table2.md`` and the PNG figures. ``precision="single"`` runs the proposed method (and its ablations) with
the float32 generated library ``mrm_f32_*`` on the same double plant; the baseline (not a generated product)
stays double and is tuned against the double proposed run, so it is the same in both precisions.

A run that diverges on a valid spec is a result: its entry in metrics.json is
``{"diverged": {"t_s", "joint", "reason"}}`` instead of the metrics, the other runs are reported as usual,
one line per diverged run goes to stderr and the exit code is 1. So is a run that loses tracking (its max |e|
exceeds the reference's amplitude, :mod:`.metrics`): reported, one stderr line per method, exit code 1.

``seeds = N`` > 1 runs every selected method on N collision seeds (:mod:`.seeds`): metrics.json gets
``statistics`` and table2.md its sections over the seeds (:mod:`.report_stats`); the figures are of the first.
Every run also gets the decomposition metrics of :mod:`.decompose` (``decomposition`` in metrics.json).

``metrics.json`` ``files`` lists every other file with its sha256, so
that a later run replaces only the tool's own files (:mod:`mrm_codegen.output`).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from mrm_codegen import output
from mrm_codegen.errors import UserError
from mrm_codegen.options import Precision
from mrm_codegen.simulate import seeds as sd
from mrm_codegen.simulate.document import critic_learning, metrics_document, run_settings, table2_text
from mrm_codegen.simulate.experiment import (
    RUNS,
    SELECT,
    Experiment,
    collision_free,
    paper_bound,
    plan_runs,
    run_first_seed,
)
from mrm_codegen.simulate.fault_run import FaultResult, plan_faults, run_faults
from mrm_codegen.simulate.outcome import Outcome, measure
from mrm_codegen.validation import load_valid_spec

__all__ = ["RECORD", "RUNS", "SELECT", "collision_free", "paper_bound", "run_simulate"]

#: the record of what ``simulate`` wrote: metrics.json's ``files`` (sha256 of table2.md and the figures)
RECORD = output.RECORDS["simulate"]


def check_options(method: str, duration: float | None, seeds: int) -> None:
    """The options that need no spec, refused before any work (one line, exit 2)."""
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise UserError(f"--seeds {seeds!r}: expected a positive whole number of collision seeds")
    if method not in SELECT:
        raise UserError(f"--method {method!r}: expected one of {', '.join(SELECT)}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise UserError(f"--duration {duration!r}: expected a positive, finite number of seconds")


def run_simulate(spec_path: str | None, out_dir: str, method: str = "all", duration: float | None = None,
                 quiet: bool = False, precision: Precision | str = Precision.DOUBLE, faults: str | None = None,
                 seeds: int = 1) -> int:
    """The ``simulate`` command: plan the runs, run them (:mod:`.experiment`, :mod:`.outcome`,
    :mod:`.fault_run`), write the folder through :mod:`mrm_codegen.output`. ``precision``: the CLI's parsed
    member (or its spelling, for a Python caller: parsed here once)."""
    precision = Precision.parse(precision)
    check_options(method, duration, seeds)
    out = Path(out_dir)
    output.check_out(out, out_dir, RECORD)  # before any work: fail in well under a second
    spec = load_valid_spec(spec_path)
    injection = plan_faults(faults, spec, duration)  # a malformed file fails here, before any run
    exp = plan_runs(spec, method, duration, precision, quiet)
    first = run_first_seed(exp, quiet)
    got = measure(exp, first, seeds, quiet)
    learning = critic_learning(exp, first.logs)
    settings = run_settings(exp, spec_path, precision, learning)
    faulted = run_faults(injection, precision, quiet)
    if faulted is not None:
        settings["faults"] = faulted.settings()
    doc = metrics_document(settings, got, learning)
    table2 = table2_text(doc, got, precision, exp.first.duration)
    from mrm_codegen.simulate.figures import write_figures  # matplotlib: loaded before the stage exists

    def fill(stage: Path) -> None:
        (stage / "table2.md").write_text(table2)
        write_figures(stage, first.logs, first.clean, quiet, learning)
        if faulted is not None:
            faulted.write(stage)
        record = {**doc, "files": output.file_record(stage, RECORD)}  # written last: it lists the others
        (stage / "metrics.json").write_text(json.dumps(record, indent=2) + "\n")

    output.replace_folder(out, out_dir, RECORD, fill)
    return _tell(exp, got, faulted, out, precision, quiet)


def _tell(exp: Experiment, got: Outcome, faulted: FaultResult | None, out: Path, precision: Precision,
          quiet: bool) -> int:
    """The summary line (not with ``quiet``), one stderr line per run that diverged or lost tracking, and the
    exit code: 1 when there is any."""
    names, seed_ids, records = exp.names, got.seed_ids, got.records
    problems = got.problems(names)
    if not quiet:
        what = "" if precision.is_default else f" ({precision} precision)"
        on = "" if len(seed_ids) == 1 else f" on {len(seed_ids)} collision seeds ({seed_ids[0]}-{seed_ids[-1]})"
        print(f"simulate: {', '.join(names)} over {exp.first.duration:g} s{on}{what} -> {out}")
        lost = [n for n in names if any(sd.LOST in r["status"].values() for r in records[n])]
        bad = [n for n in names if any(r["diverged"] for r in records[n])]
        if lost or bad:
            print("simulate: " + "; ".join(f"{k}: {', '.join(v)}" for k, v in (("tracking lost", lost),
                                                                              ("diverged", bad)) if v)
                  + " (not performance figures; exit code 1)")
    for name in names:
        if name in exp.diverged:
            sys.stderr.write(f"mrm-codegen: simulate: {exp.diverged[name].line()}\n")
    for line in problems:
        sys.stderr.write(f"mrm-codegen: simulate: {line}\n")
    fault_diverged = faulted.diverged if faulted is not None else []
    for d in fault_diverged:
        sys.stderr.write(f"mrm-codegen: simulate: {d.line()}\n")
    return 1 if exp.diverged or fault_diverged or problems else 0
