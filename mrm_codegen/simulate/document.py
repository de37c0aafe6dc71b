"""What ``simulate`` writes, as text and JSON: metrics.json's document (the settings that say what was run,
then each run's metrics) and table2.md. The key order is the files' order: a change here changes the bytes
of every simulate output."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mrm_codegen import __version__, output
from mrm_codegen.options import Precision
from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate.decompose import PERCENTILE, REVERSAL_WINDOW_S
from mrm_codegen.simulate.experiment import LOG_EVERY, Experiment
from mrm_codegen.simulate.outcome import Outcome
from mrm_codegen.spec import shipped_spec_path, spec_sha256

#: table2.md's note when the proposed method ran the float32 library
SINGLE_NOTE = ("Controller precision: the proposed method and its ablations run the **float32** generated "
               "library (mrm_f32_*) on the same double plant; the baselines (B1, B4) run in double.")


def run_settings(exp: Experiment, spec_path: str | None, precision: Precision, learning: Any) -> dict[str, Any]:
    """metrics.json's ``settings``: the spec, the timing, the plant and the collisions of the runs, how the
    metrics are taken, the precision (only when not the default), the baselines' tunings and the
    zero-initialised run of ``learning`` (:func:`critic_learning`)."""
    from mrm_codegen.simulate.generated import SIM_MATH_RECORD  # here: the C back end is loaded by the run anyway
    from mrm_codegen.symbolic.baseline import BOUNDARY_LAYER

    spec, first = exp.spec, exp.first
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
    if not precision.is_default:  # recorded only when not the default, so a double run's files stay as they were
        settings["controller_precision"] = {"proposed": "single (float32 library mrm_f32_*, double plant)",
                                            "baseline": "double", "super_twisting": "double"}
    if exp.tuning is not None:
        t = exp.tuning
        settings["baseline"] = {"k_r_Nm": list(t.gains), "phi_b_rad_s": BOUNDARY_LAYER,
                                "target_mean_abs_u_Nm": list(t.target_mean_abs_u),
                                "achieved_mean_abs_u_Nm": list(t.achieved_mean_abs_u),
                                "matched": list(t.matched), "tuning_runs": t.runs}
    if exp.st_tuning is not None:
        settings["super_twisting"] = exp.st_tuning.record()
    if learning is not None:
        settings["zero_init_run"] = learning.settings["zero_init_run"]
    return settings


def critic_learning(exp: Experiment, logs: dict[str, Any]) -> Any:
    """The Fig. 15 analogue and table2.md's critic learning of the proposed run (with its zero-initialised
    twin, :func:`.learning.for_simulate`), or None when the proposed run has too short a log or did not run."""
    if "proposed" not in logs or len(logs["proposed"].t) < 3:
        return None
    from mrm_codegen.simulate.learning import for_simulate

    return for_simulate(exp.spec, exp.duration, logs["proposed"], exp.prec["proposed"], LOG_EVERY)


def metrics_document(settings: dict[str, Any], got: Outcome, learning: Any) -> dict[str, Any]:
    """metrics.json without its file record (written last, it lists the others)."""
    doc = {"settings": settings, "methods": got.results, "measured": got.measured, "checks": got.checks,
           "decomposition": {"reversal_window_s": REVERSAL_WINDOW_S, "percentile": PERCENTILE,
                             "methods": got.decomposed}}
    if learning is not None:
        doc["learning"] = learning.summary()
    if got.stats is not None:
        doc["statistics"] = got.stats
    return doc


def table2_text(doc: dict[str, Any], got: Outcome, precision: Precision, duration: float) -> str:
    """table2.md: Table 2's analogue, then the decomposition, the statistics over the seeds and the critic
    learning sections."""
    from mrm_codegen.simulate.report import table2_markdown
    from mrm_codegen.simulate.report_stats import decomposition_markdown, statistics_markdown

    settings = doc["settings"]
    tunings = {k: settings.get(k) for k in ("baseline", "super_twisting")}
    sections = [decomposition_markdown(got.decomposed, got.results, got.checks),
                statistics_markdown(got.stats) if got.stats else ""]
    if "learning" in doc:
        from mrm_codegen.simulate.learning import learning_markdown

        sections.append(learning_markdown(doc["learning"], duration))
    note = None if precision.is_default else SINGLE_NOTE
    return table2_markdown(got.results, got.measured, got.checks, note, sections, tunings=tunings)
