"""``mrm-codegen simulate``: the reference simulation of the paper's experiment (issue 4).

Runs the chosen methods through the compiled loop (each also collision-free, for the Fig. 5 analogue and
the recovery band), and writes, atomically (temporary folder, then one rename): ``metrics.json``,
``table2.md`` and the PNG figures; ``metrics.json`` ``files`` lists the others with their sha256, so
that a later run replaces only the tool's own files (:mod:`mrm_codegen.output`).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

from mrm_codegen import __version__, output
from mrm_codegen.errors import UserError
from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate.closed_loop import run_scenario
from mrm_codegen.simulate.scenario import make_scenario
from mrm_codegen.spec import load_spec, shipped_spec_path, spec_sha256
from mrm_codegen.spec.schema import Spec

#: (name, method, ablations) of every run of ``--method all``
RUNS = (("proposed", "proposed", ()), ("baseline", "baseline", ()), ("proposed_u3_off", "proposed", ("u3",)),
        ("proposed_u2_off", "proposed", ("u2",)), ("proposed_tauF_off", "proposed", ("tauF",)))
SELECT = {"proposed": ("proposed",), "baseline": ("baseline",), "all": tuple(r[0] for r in RUNS)}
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
                 quiet: bool = False) -> int:
    if method not in SELECT:
        raise UserError(f"--method {method!r}: expected one of {', '.join(SELECT)}")
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise UserError(f"--duration {duration!r}: expected a positive, finite number of seconds")
    out = Path(out_dir)
    output.check_out(out, out_dir, RECORD)  # before any work: fail in well under a second
    spec = load_spec(spec_path)
    runs = [r for r in RUNS if r[0] in SELECT[method]]
    from mrm_codegen.simulate.baseline_tuning import tune_baseline
    from mrm_codegen.symbolic.baseline import BOUNDARY_LAYER

    scen = {}
    tuning = None
    for name, m, abl in runs:
        gains = None
        if m == "baseline":
            tuning = tune_baseline(spec, duration, None)
            gains = tuning.gains
        # the collision-free twin of the proposed run gives the Fig. 5 analogue
        scen[name] = (make_scenario(spec, m, duration, abl, None, gains),
                      make_scenario(collision_free(spec), m, duration, abl, None, gains) if name == "proposed"
                      else None)
    total = sum(a.K + (b.K if b is not None else 0) for a, b in scen.values())
    from tqdm import tqdm

    logs, clean = {}, {}
    with tqdm(total=total, disable=quiet, unit="sample", unit_scale=True, desc="simulate", leave=False) as bar:
        for name, (s, s_free) in scen.items():
            bar.set_postfix_str(name)
            logs[name] = run_scenario(s, "c", LOG_EVERY, bar.update)
            if s_free is not None:
                clean[name] = run_scenario(s_free, "c", LOG_EVERY, bar.update)
    results, checks = {}, {}
    for name in scen:
        results[name], checks[name] = mx.joint_metrics(logs[name])
    first = next(iter(scen.values()))[0]
    path = Path(spec_path) if spec_path is not None else shipped_spec_path()
    settings = {
        "mrm_codegen_version": __version__, "spec": output.shown_path(path), "spec_sha256": spec_sha256(path),
        "duration_s": first.duration, "controller_period_s": first.T, "controller_rate_hz": 1.0 / first.T,
        "plant_dt_s": first.h, "plant_integrator": "RK4, fixed step", "zero_order_hold": True,
        "plant_level": first.ps.level, "collision_mode": spec.plant.collisions.mode, "seed": first.seed,
        "n_collisions": len(first.pulses), "controller_impl": "c", "log_rate_hz": 1.0 / (first.T * LOG_EVERY),
        "errors": "true plant errors e = q - q_d, edot = qd - qd_d", "steady_start_s": mx.STEADY_START_S,
        "collision_window_post_s": mx.POST_S, "recovery_dwell_s": mx.DWELL_S,
        "recovery": "time after the pulse end until |e|, |edot| stay inside the steady band for the dwell",
        "collisions": [list(c) for c in logs[runs[0][0]].collisions],
    }
    if tuning is not None:
        settings["baseline"] = {"k_r_Nm": list(tuning.gains), "phi_b_rad_s": BOUNDARY_LAYER,
                                "target_mean_abs_u_Nm": list(tuning.target_mean_abs_u),
                                "achieved_mean_abs_u_Nm": list(tuning.achieved_mean_abs_u),
                                "matched": list(tuning.matched), "tuning_runs": tuning.runs}
    doc = {"settings": settings, "methods": results, "checks": checks}
    from mrm_codegen.simulate.figures import write_figures
    from mrm_codegen.simulate.report import table2_markdown

    _write_atomic(out, out_dir, doc, table2_markdown(results), lambda tmp: write_figures(tmp, logs, clean))
    if not quiet:
        print(f"simulate: {', '.join(scen)} over {first.duration:g} s -> {out}")
    return 0
