"""The sensitivity and culprit sections of docs/simulation.md (issue 21), run and written by the tool.

    python tools/sensitivity.py                   # run both, print the sections
    python tools/sensitivity.py --write           # and write them into docs/simulation.md (between the markers)
    python tools/sensitivity.py --check           # exit 1 when the committed sections differ from this run's
    python tools/sensitivity.py --only culprit    # one of the two sections (sensitivity, culprit)

Sensitivity: the shipped reference spec with its sensors, the controller's sgn of (32), the sampling period
or the collisions changed, one change per row, for the proposed method and the B1 baseline (its k_r tuned
once on the nominal run and reused). Culprit: every printed element of specs/paper.toml switched on its own,
in both directions, and the fixes the paper cannot track without (backward elimination); the run of
specs/paper_minfix.toml is checked against that set. Every run is the compiled loop on the spec's collision
seed, so the output is the same bits on every machine and ``--check`` can compare text (about 40 runs of
80 s and the baseline's 21 tuning runs: several minutes on two cores; ``--duration`` shortens them, but then
the sections are not the committed ones and ``--write`` refuses).

A maintenance tool of the repository, not part of the installed package.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "simulation.md"
COMMAND = "python tools/sensitivity.py --write"
SECTIONS = ("sensitivity", "culprit")


def run_sensitivity(duration: float | None, workers: int, log) -> str:
    from mrm_codegen.simulate import sensitivity as sv
    from mrm_codegen.simulate import sensitivity_report as rep
    from mrm_codegen.simulate.baseline_tuning import tune_baseline

    variants = sv.sensitivity_variants()
    runner = sv.Runner(duration, workers, log)
    proposed = runner.run(variants)
    nominal = variants[0].spec()
    tuning = tune_baseline(nominal, duration, None)
    baseline = runner.run([v for v in variants if not v.ablations], "baseline", tuning.gains)
    from mrm_codegen.simulate.scenario import make_scenario

    s = make_scenario(nominal, "proposed", duration)
    settings = {"spec": "specs/reference.toml", "duration_s": s.duration, "seed": s.seed,
                "n_collisions": len(s.pulses), "baseline_k_r": tuning.gains}
    log(f"sensitivity: {runner.runs} runs + {tuning.runs} tuning runs")
    return rep.sensitivity_section(proposed, baseline, settings)


def run_culprit(duration: float | None, workers: int, log) -> str:
    import tomllib

    from mrm_codegen.simulate import sensitivity as sv
    from mrm_codegen.simulate import sensitivity_report as rep
    from mrm_codegen.simulate.scenario import make_scenario

    printed_v, fixed_v = sv.culprit_variants()
    runner = sv.Runner(duration, workers, log)
    printed, fixed = runner.run(printed_v), runner.run(fixed_v)
    elim = sv.minimal_fixes(runner, printed)
    bound_elim = sv.minimal_fixes(runner, printed, accept=sv.meets_steady_e_bound)
    minfix = matches = None
    path = ROOT / "specs" / "paper_minfix.toml"
    if path.exists():
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
        matches = not sv.differences(doc, sv.minfix_document(elim.fixes))
        minfix = runner.run([sv.Variant("paper_minfix", "specs/paper_minfix.toml", "paper_minfix.toml")])[0]
    s = make_scenario(printed_v[0].spec(), "proposed", duration)
    log(f"culprit: {runner.runs} runs")
    return rep.culprit_section(printed, fixed, elim, bound_elim, minfix, matches,
                               {"duration_s": s.duration, "seed": s.seed})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--write", action="store_true", help="write the sections into docs/simulation.md")
    ap.add_argument("--check", action="store_true", help="exit 1 when docs/simulation.md's sections differ")
    ap.add_argument("--only", choices=SECTIONS, action="append", help="run only this section (repeatable)")
    ap.add_argument("--duration", type=float, default=None, help="seconds per run (default: the spec's 80 s)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if args.write and args.duration is not None:
        ap.error("--write records the spec's duration; drop --duration")
    sys.path.insert(0, str(ROOT))  # this checkout's package, whatever is installed
    from mrm_codegen.simulate.sensitivity_report import markers, replace_section, section_of

    t0 = time.perf_counter()

    def log(msg: str) -> None:
        if not args.quiet:
            print(f"[{time.perf_counter() - t0:5.0f} s] {msg}", file=sys.stderr, flush=True)

    run = {"sensitivity": run_sensitivity, "culprit": run_culprit}
    text = DOC.read_text(encoding="utf-8")
    differ = []
    for name in args.only or SECTIONS:
        body = run[name](args.duration, args.workers, log)
        start, end = markers(name, COMMAND)
        print(f"{start}\n{body}{end}")
        if args.check and section_of(text, start, end) != body:
            differ.append(name)
        text = replace_section(text, start, end, body)
    if args.write:
        DOC.write_text(text, encoding="utf-8")
        log(f"wrote {DOC.relative_to(ROOT)}")
    for name in differ:
        print(f"sensitivity.py: the {name} section of docs/simulation.md differs from this run", file=sys.stderr)
    return 1 if differ else 0


if __name__ == "__main__":
    raise SystemExit(main())
