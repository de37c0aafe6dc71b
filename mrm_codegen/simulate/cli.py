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

import dataclasses
import json
import math
import sys
from pathlib import Path

from mrm_codegen import __version__, output
from mrm_codegen.errors import UserError
from mrm_codegen.options import Precision
from mrm_codegen.progress import stage
from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate import seeds as sd
from mrm_codegen.simulate.decompose import PERCENTILE, REVERSAL_WINDOW_S, decomposition
from mrm_codegen.simulate.divergence import Divergence, SimulationDiverged
from mrm_codegen.simulate.runs import run_scenario
from mrm_codegen.simulate.scenario import make_scenario
from mrm_codegen.spec import shipped_spec_path, spec_sha256
from mrm_codegen.spec.schema import Spec
from mrm_codegen.validation import load_valid_spec

#: (name, method, ablations) of every run of ``--method all``
RUNS = (("proposed", "proposed", ()), ("baseline", "baseline", ()), ("proposed_u3_off", "proposed", ("u3",)),
        ("proposed_u2_off", "proposed", ("u2",)), ("proposed_tauF_off", "proposed", ("tauF",)),
        # docs/baseline.md B3: no identifier NN, no p-player (no game); and without û3 as well
        ("b3_no_game", "proposed", ("nn", "p_player")), ("b3_no_game_u3_off", "proposed", ("nn", "p_player", "u3")),
        # docs/baseline.md B4: the strong existing method, tuned at the proposed method's torque variation
        ("super_twisting", "super_twisting", ()))
SELECT = {"proposed": ("proposed",), "baseline": ("baseline",), "super_twisting": ("proposed", "super_twisting"),
          "b3": ("proposed", "proposed_u3_off", "b3_no_game", "b3_no_game_u3_off"), "all": tuple(r[0] for r in RUNS)}
LOG_EVERY = 4  # 1 kHz logs at T = 0.25 ms: metrics and figures resolve 20-80 ms pulses


def collision_free(spec: Spec) -> Spec:
    return dataclasses.replace(spec, plant=dataclasses.replace(
        spec.plant, collisions=dataclasses.replace(spec.plant.collisions, mode="none")))


#: the record of what ``simulate`` wrote: metrics.json's ``files`` (sha256 of table2.md and the figures)
RECORD = output.RECORDS["simulate"]


def _write_atomic(out: Path, shown: str, doc: dict, table2: str, writer) -> None:
    def fill(stage: Path) -> None:
        (stage / "table2.md").write_text(table2)
        writer(stage)
        record = {**doc, "files": output.file_record(stage, RECORD)}  # written last: it lists the others
        (stage / "metrics.json").write_text(json.dumps(record, indent=2) + "\n")

    output.replace_folder(out, shown, RECORD, fill)




def run_simulate(spec_path: str | None, out_dir: str, method: str = "all", duration: float | None = None,
                 quiet: bool = False, precision: Precision | str = Precision.DOUBLE, faults: str | None = None,
                 seeds: int = 1) -> int:
    """``precision``: the CLI's parsed member (or its spelling, for a Python caller: parsed here once)."""
    precision = Precision.parse(precision)
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise UserError(f"--seeds {seeds!r}: expected a positive whole number of collision seeds")
    if method not in SELECT:
        raise UserError(f"--method {method!r}: expected one of {', '.join(SELECT)}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise UserError(f"--duration {duration!r}: expected a positive, finite number of seconds")
    out = Path(out_dir)
    output.check_out(out, out_dir, RECORD)  # before any work: fail in well under a second
    spec = load_valid_spec(spec_path)
    plan = fault_scenario = None
    if faults is not None:  # a malformed file fails here, before any run and with nothing written
        from mrm_codegen.simulate.fault_report import recovery_bound
        from mrm_codegen.simulate.faults import load_faults

        plan = load_faults(faults, spec.n)
        fault_scenario = make_scenario(collision_free(spec), "proposed", duration)
        plan.check_fits(fault_scenario.duration, max(recovery_bound(spec.gains.alpha_e)) + mx.DWELL_S,
                        mx.STEADY_START_S)
    runs = [r for r in RUNS if r[0] in SELECT[method]]
    from mrm_codegen.simulate.baseline_tuning import tune_baseline
    from mrm_codegen.simulate.super_twisting_tuning import tune_super_twisting
    from mrm_codegen.symbolic.baseline import BOUNDARY_LAYER

    scen = {}
    prec: dict[str, Precision] = {}  # controller precision of each run
    tuning = st_tuning = None
    diverged: dict[str, Divergence] = {}
    for name, m, abl in runs:
        gains = None
        if m in ("baseline", "super_twisting"):
            try:
                if m == "baseline":
                    tuning = tune_baseline(spec, duration, None, quiet)
                    gains = tuning.gains
                else:  # docs/baseline.md B4: (k1, k2) at the proposed method's torque total variation
                    st_tuning = tune_super_twisting(spec, duration, None, quiet)
                    gains = st_tuning.gains
            except SimulationDiverged as exc:  # the gain search runs the proposed method and baselines
                d = exc.divergence
                what = "k_r" if m == "baseline" else "(k1, k2)"
                diverged[name] = dataclasses.replace(d, method=name, reason=f"{d.method} run of the {what} tuning: "
                                                     f"{d.reason}")
                continue
        # the collision-free twin of the proposed run gives the Fig. 5 analogue
        prec[name] = precision if m == "proposed" else Precision.DOUBLE
        scen[name] = (make_scenario(spec, m, duration, abl, None, gains),
                      make_scenario(collision_free(spec), m, duration, abl, None, gains) if name == "proposed"
                      else None)
    total = sum(a.K + (b.K if b is not None else 0) for a, b in scen.values())
    logs, clean = {}, {}
    clean_diverged: dict[str, Divergence] = {}
    with stage("simulate", total, quiet, unit="sample") as bar:
        for name, (s, s_free) in scen.items():
            bar.set_postfix_str(name)
            try:
                logs[name] = run_scenario(s, "c", LOG_EVERY, bar.update, prec[name])
            except SimulationDiverged as exc:
                diverged[name] = dataclasses.replace(exc.divergence, method=name)
                continue
            if s_free is not None:
                try:
                    clean[name] = run_scenario(s_free, "c", LOG_EVERY, bar.update, prec[name])
                except SimulationDiverged as exc:
                    clean_diverged[name] = exc.divergence
    results, checks, measured, decomposed = {}, {}, {}, {}
    for name, m, _ in runs:
        if name in diverged:
            results[name], checks[name] = {"diverged": diverged[name].as_json()}, {}
            decomposed[name] = None
        else:
            results[name], checks[name] = mx.joint_metrics(logs[name])
            measured[name] = mx.measured_metrics(logs[name])
            decomposed[name] = decomposition(logs[name], spec.gains.alpha_e, *paper_bound(m))
            if name in clean_diverged:
                checks[name]["collision_free_diverged"] = clean_diverged[name].as_json()
    seed_ids = sd.seed_list(spec.plant.collisions.seed, seeds)
    records = {name: [sd.seed_record(results[name], measured.get(name), checks[name], spec.n)] for name, _, _ in runs}
    if seeds > 1:  # the other seeds: the same scenarios, metrics only (the figures are of the first seed)
        more = sd.run_seeds({k: v[0] for k, v in scen.items()}, prec, seed_ids[1:], LOG_EVERY, quiet)
        for name in records:
            records[name] += [more[name][s] for s in seed_ids[1:]] if name in more else [
                sd.not_run(spec.n) for _ in seed_ids[1:]]
    from mrm_codegen.simulate.generated import SIM_MATH_RECORD  # here: the C back end is loaded by the run anyway

    first = next(iter(scen.values()))[0] if scen else make_scenario(spec, "proposed", duration, (), None, None)
    path = Path(spec_path) if spec_path is not None else shipped_spec_path()
    settings = {
        "mrm_codegen_version": __version__, "spec": output.shown_spec(spec_path), "spec_sha256": spec_sha256(path),
        **({"urdf": spec.urdf_chain.record()} if spec.urdf_chain is not None else {}),
        "duration_s": first.duration, "controller_period_s": first.T, "controller_rate_hz": 1.0 / first.T,
        "plant_dt_s": first.h, "plant_integrator": "RK4, fixed step", "zero_order_hold": True,
        "plant_level": first.ps.level, "collision_mode": spec.plant.collisions.mode, "seed": first.seed,
        "n_collisions": len(first.pulses), "controller_impl": "c", "math": SIM_MATH_RECORD,
        "log_rate_hz": 1.0 / (first.T * LOG_EVERY),
        "errors": "true plant errors e = q - q_d, edot = qd - qd_d", "steady_start_s": mx.STEADY_START_S,
        "measured": "the controller's e = q_link - q_d (quantised link encoder) and edot = x_i2 - qd_d (its "
                    "velocity estimate); same windows as methods",
        "collision_window_post_s": mx.POST_S, "recovery_dwell_s": mx.DWELL_S,
        "recovery": "time after the pulse end until |e|, |edot| stay inside the steady band for the dwell",
        "collisions": [[p.t0, p.duration, p.joint, p.amplitude] for p in first.pulses],
    }
    note = None
    if not precision.is_default:  # recorded only when not the default, so a double run's files stay as they were
        settings["controller_precision"] = {"proposed": "single (float32 library mrm_f32_*, double plant)",
                                            "baseline": "double", "super_twisting": "double"}
        note = ("Controller precision: the proposed method and its ablations run the **float32** generated "
                "library (mrm_f32_*) on the same double plant; the baselines (B1, B4) run in double.")
    if tuning is not None:
        settings["baseline"] = {"k_r_Nm": list(tuning.gains), "phi_b_rad_s": BOUNDARY_LAYER,
                                "target_mean_abs_u_Nm": list(tuning.target_mean_abs_u),
                                "achieved_mean_abs_u_Nm": list(tuning.achieved_mean_abs_u),
                                "matched": list(tuning.matched), "tuning_runs": tuning.runs}
    if st_tuning is not None:
        settings["super_twisting"] = st_tuning.record()
    doc = {"settings": settings, "methods": results, "measured": measured, "checks": checks,
           "decomposition": {"reversal_window_s": REVERSAL_WINDOW_S, "percentile": PERCENTILE,
                             "methods": decomposed}}
    learning = None
    if "proposed" in logs and len(logs["proposed"].t) >= 3:  # Fig. 15 analogue, table2.md's critic learning
        from mrm_codegen.simulate.learning import for_simulate

        learning = for_simulate(spec, duration, logs["proposed"], prec["proposed"], LOG_EVERY)
        settings["zero_init_run"] = learning.settings["zero_init_run"]
        doc["learning"] = learning.summary()
    names = [r[0] for r in runs]
    stats = sd.statistics(names, seed_ids, records, spec.n, spec.plant.collisions.seed if tuning else None) \
        if seeds > 1 else None
    if stats is not None:
        doc["statistics"] = stats
    from mrm_codegen.simulate.figures import write_figures
    from mrm_codegen.simulate.report import table2_markdown
    from mrm_codegen.simulate.report_stats import decomposition_markdown, statistics_markdown

    write_faults = None
    fault_diverged: list[Divergence] = []
    if plan is not None and fault_scenario is not None:
        from mrm_codegen.simulate import fault_report

        nominal, flogs = fault_report.run_plan(fault_scenario, plan, precision, quiet)
        fdoc = fault_report.report(fault_scenario, plan, output.shown_spec(faults), spec_sha256(Path(faults)),
                                   precision, nominal, flogs)
        settings["faults"] = {"file": fdoc["settings"]["faults_file"], "report": "faults.md, faults.json",
                              "passed": f"{fdoc['summary']['n_pass']} of {fdoc['summary']['n_faults']}"}
        fault_diverged = [dataclasses.replace(lg.diverged, method=f"fault {k + 1} ({f.name})")
                          for k, (f, lg) in enumerate(zip(plan.faults, flogs, strict=True)) if lg.diverged is not None]

        def write_faults(tmp: Path) -> None:
            fault_report.write_report(tmp, fdoc, nominal, flogs, plan)

    def writer(tmp: Path) -> None:
        write_figures(tmp, logs, clean, quiet, learning)
        if write_faults is not None:
            write_faults(tmp)

    tunings = {k: settings.get(k) for k in ("baseline", "super_twisting")}
    sections = [decomposition_markdown(decomposed, results, checks), statistics_markdown(stats) if stats else ""]
    if learning is not None:
        from mrm_codegen.simulate.learning import learning_markdown

        sections.append(learning_markdown(doc["learning"], first.duration))
    _write_atomic(out, out_dir, doc, table2_markdown(results, measured, checks, note, sections, tunings=tunings),
                  writer)
    problems = sd.problem_lines(names, seed_ids, records)
    if not quiet:
        what = "" if precision.is_default else f" ({precision} precision)"
        on = "" if seeds == 1 else f" on {seeds} collision seeds ({seed_ids[0]}-{seed_ids[-1]})"
        print(f"simulate: {', '.join(names)} over {first.duration:g} s{on}{what} -> {out}")
        lost = [n for n in names if any(sd.LOST in r["status"].values() for r in records[n])]
        bad = [n for n in names if any(r["diverged"] for r in records[n])]
        if lost or bad:
            print("simulate: " + "; ".join(f"{k}: {', '.join(v)}" for k, v in (("tracking lost", lost),
                                                                              ("diverged", bad)) if v)
                  + " (not performance figures; exit code 1)")
    for name, _, _ in runs:
        if name in diverged:
            sys.stderr.write(f"mrm-codegen: simulate: {diverged[name].line()}\n")
    for line in problems:
        sys.stderr.write(f"mrm-codegen: simulate: {line}\n")
    for d in fault_diverged:
        sys.stderr.write(f"mrm-codegen: simulate: {d.line()}\n")
    return 1 if diverged or fault_diverged or problems else 0


def paper_bound(kind: str) -> tuple[tuple[float, float], str]:
    """The paper's Section IV steady bound that applies to a run of this method kind, and whose it is: the
    proposed method's for the proposed controller and its variants, the existing method's for the others."""
    from mrm_codegen.simulate.report import PAPER_STEADY

    return (PAPER_STEADY["proposed"], "proposed") if kind == "proposed" else (PAPER_STEADY["baseline"], "existing")
