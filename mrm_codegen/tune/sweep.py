"""``mrm-codegen sweep``: Monte Carlo robustness of one spec — collision seeds × plant draws (Table 1's ρ and
any ``--vary`` ranges) on Dask distributed; distributions, worst cases (each written as a spec that
``mrm-codegen simulate`` re-runs), a figure, ``report.md`` and ``report.json``."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from mrm_codegen import output
from mrm_codegen.progress import stage
from mrm_codegen.spec.dump import dump_spec
from mrm_codegen.tune import engine, report, space, task
from mrm_codegen.validation import load_valid_spec

RECORD = output.RECORDS["sweep"]
#: worst cases kept per metric
N_WORST = 3


def plan(seeds: int, draws: int) -> list[task.Run]:
    """Seeds 1..N of the collision schedule × draws 0..M−1 of the plant (draw 0: the spec's own plant)."""
    return [task.Run(s, d) for s in range(1, seeds + 1) for d in range(draws)]


def run_sweep(spec_path: str | None, out_dir: str, seeds: int, draws: int, vary_texts: list[str],
              scheduler: str | None, duration: float, quiet: bool = False) -> int:
    out = Path(out_dir)
    output.check_out(out, out_dir, RECORD)
    task.check_duration(duration)
    vary = tuple(space.parse_vary(v) for v in vary_texts)
    engine.check_address(scheduler)
    spec = load_valid_spec(spec_path)
    doc = space.document(spec)
    # every draw is validated before any work: a --vary range the spec refuses fails here, nothing written
    for v in vary:
        for bound in (v.low, v.high):
            d = space.plant_draw(doc, 0, 1)
            old = space.get_field(d, v.path)
            space.set_field(d, v.path, [bound] * len(old) if isinstance(old, list) else bound)
            space.build(d, f"--vary {v.path}={v.low}:{v.high}")
    runs = plan(seeds, draws)
    results: list[dict[str, Any] | None] = [None] * len(runs)
    with engine.dask_client(scheduler) as client:
        nominal: dict[str, Any] = {}
        calls: list[tuple[tuple, dict]] = [((doc, {}, ()), {"duration": duration, "checks": task.CONDITION_CHECKS})]
        calls += [((doc, {}, (r,)), {"duration": duration, "checks": task.PLANT_CHECKS, "vary": vary}) for r in runs]
        with stage("sweep", len(calls), quiet, unit="task") as bar:
            def done(k: int, res: dict[str, Any]) -> None:
                if k == 0:
                    nominal.update(res)
                else:
                    results[k - 1] = res
                bar.update(1)
            engine.run_all(client, task.evaluate, calls, done)
    rows = [_row(r) for r in results if r is not None]
    for row in rows:  # the drawn --vary values and the p-player's effect at them (docs/tuning.md)
        if row["seed"] is not None:
            row.update(space.drawn(doc, row["draw"], row["seed"], vary))
    shown = output.shown_spec(spec_path)
    doc_json = report.sweep_json(shown, spec.meta.name, duration, seeds, draws, vary, nominal, rows)
    worst = report.worst_cases(rows, N_WORST)

    def fill(stage_dir: Path) -> None:
        (stage_dir / "worst").mkdir()
        for w in worst:
            d = space.plant_draw(doc, w["draw"], w["seed"], vary)
            text = dump_spec(space.build(d, "worst case"), folder=(out / w["spec"]).parent)  # its final folder
            (stage_dir / w["spec"]).write_text(text, encoding="utf-8")
        report.sweep_figure(rows, stage_dir / "sweep.png")
        doc_json["worst"] = worst
        (stage_dir / "report.md").write_text(report.sweep_markdown(doc_json, out_dir), encoding="utf-8")
        doc_json["files"] = output.file_record(stage_dir, RECORD)
        (stage_dir / "report.json").write_text(json.dumps(doc_json, indent=1) + "\n", encoding="utf-8")

    output.replace_folder(out, out_dir, RECORD, fill)
    if not quiet:
        e = doc_json["summary"]["steady_max_abs_e"]
        print(f"sweep {spec.meta.name}: {len(rows)} runs, steady max |e| median {report.fmt(e['median'])}"
              f" rad, worst {report.fmt(e['max'])} rad; required conditions "
              f"{'all PROVED' if doc_json['nominal']['certified'] else 'not all PROVED'} -> {out}/report.md",
              file=sys.stdout)
    return 0


def _row(r: dict[str, Any]) -> dict[str, Any]:
    run = r["runs"][0] if r.get("runs") else {}
    return {"seed": run.get("seed"), "draw": run.get("draw"), "diverged": run.get("diverged"),
            **{k: run.get(k) for k in task.METRICS},
            "plant_conditions_proved": all(c["verdict"] == "PROVED" for c in r.get("conditions", [])),
            "error": r.get("error")}
