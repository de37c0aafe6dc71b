"""The 100-seed steady |e| check (issue 4 acceptance, issue 11 item 5): the proposed method's 80-s experiment
on collision seeds 1000-1099, with the double and with the float32 generated controller library on the same
double plant; per seed the steady max |e| of the worse joint (t >= 5 s, outside the collision windows,
``simulate/metrics.py``) against the paper's 2e-3 rad.

    python bench/bench_seeds.py [--quick] [--workers 2] [--perturbations 2]

``--perturbations K`` runs every seed also with K parameter perturbations of a few ulp (w_c0 and the other
computed controller parameters, every plant parameter: tests/closed_loop_cases.py): the loop is chaotic at
the count level, so another machine's run of a seed is another draw, and the section then gives the worst
case over seeds x (1 + K) cases beside this machine's table (docs/simulation.md "Bounds over perturbations").

Writes its section of docs/simulation.md (between the bench_seeds markers; the rest of the file is left
alone) and prints it. Not a timed test: 200 runs of 80 s take minutes on two cores, (1 + K) times that.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from doc_section import write_section  # bench/: the script's own folder

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "simulation.md"
START, END = "<!-- bench_seeds:start -->", "<!-- bench_seeds:end -->"
SEED0 = 1000
BOUND = 2e-3  # rad, the paper's steady |e| bound for the proposed method (Section IV)
LABEL = {"double": "double (`mrm_aci_*`)", "single": "float32 (`mrm_f32_aci_*`)"}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="10 seeds, 20 s (smoke run; the doc is not written)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--perturbations", type=int, default=0, metavar="K",
                    help="also run every seed with K parameter perturbations of a few ulp")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT / "tests"))  # the perturbations the closed-loop tests use
    import numpy as np
    from closed_loop_cases import perturbations

    from mrm_codegen.simulate import metrics
    from mrm_codegen.simulate.c_loop import run_c
    from mrm_codegen.simulate.scenario import make_scenario
    from mrm_codegen.spec import load_spec

    spec = load_spec(None)
    n_seeds, duration = (10, 20.0) if args.quick else (100, None)
    cases = perturbations(args.perturbations)
    scens = [make_scenario(spec, "proposed", duration, seed=SEED0 + k) for k in range(n_seeds)]
    rows, worst = {}, {}
    for precision in ("double", "single"):
        def one(job, precision=precision):
            k, edit = job
            s = scens[k] if edit is None else make_scenario(spec, "proposed", duration, seed=SEED0 + k,
                                                            edit_params=edit)
            res, _ = metrics.joint_metrics(run_c(s, log_every=4, precision=precision))
            return ([res[j]["steady_max_abs_e"] for j in sorted(res)], [res[j]["mean_abs_e"] for j in sorted(res)])

        t0 = time.perf_counter()
        jobs = [(k, edit) for edit in cases for k in range(n_seeds)]
        with ThreadPoolExecutor(max_workers=args.workers) as pool:
            out = list(pool.map(one, jobs))
        wall = time.perf_counter() - t0
        # (case, seed): the worse joint per run; row 0 is this machine's parameters
        by_case = np.array([o[0] for o in out]).max(axis=1).reshape(len(cases), n_seeds)
        mean_e = np.array([o[1] for o in out[:n_seeds]])
        rows[precision] = (by_case[0], mean_e, wall / len(cases))
        worst[precision] = by_case
        print(f"{precision}: {wall:.0f} s for {len(jobs)} runs", flush=True)

    d_steady = rows["single"][0] - rows["double"][0]
    lines = [START,
             f"Over {n_seeds} collision seeds ({SEED0}–{SEED0 + n_seeds - 1}, {scens[0].duration:g} s each, the "
             "shipped reference spec; `python bench/bench_seeds.py`), steady max |e| of the worse joint per seed "
             f"against the paper's 2e-3 rad, the controller in each precision on the same double plant:",
             "",
             "| controller | median steady max \\|e\\| [rad] | worst [rad] | seeds ≥ 2e-3 rad | mean \\|e\\| J1 / J2 "
             "[rad] (mean over seeds) | wall time |",
             "|---|---:|---:|---:|---:|---:|"]
    for precision, (steady, mean_e, wall) in rows.items():
        lines.append(f"| {LABEL[precision]} | {np.median(steady):.3g} | {steady.max():.3g} | "
                     f"{int(np.sum(steady >= BOUND))} of {n_seeds} | {mean_e[:, 0].mean():.3g} / "
                     f"{mean_e[:, 1].mean():.3g} | {wall:.0f} s |")
    over = {p: [SEED0 + k for k in np.flatnonzero(r[0] >= BOUND)] for p, r in rows.items()}
    lines += ["", "Seeds at or above the bound: " + "; ".join(
        f"{p} {', '.join(f'{s} ({rows[p][0][s - SEED0]:.3g} rad)' for s in ss) or 'none'}" for p, ss in over.items())
        + ".",
              "",
              f"Per seed, float32 − double steady max |e|: median {np.median(d_steady):+.2g} rad, range "
              f"[{d_steady.min():+.2g}, {d_steady.max():+.2g}] rad — the loop is chaotic at the count level "
              "(above), so the two precisions are two samples of the same distribution, not a rounding of "
              "each other."]
    if len(cases) > 1:
        k_p = len(cases) - 1
        lines += ["", f"The same seeds with {k_p} parameter perturbation{'s' if k_p > 1 else ''} each (w_c0 and the "
                  "other computed controller parameters, every plant parameter, 1–4 ulp, `--perturbations "
                  f"{k_p}`; tests/closed_loop_cases.py), worst over seeds × {len(cases)} cases:", "",
                  "| controller | worst [rad] | (seed, case) | runs ≥ 2e-3 rad | seeds with a case ≥ 2e-3 rad | "
                  "per seed max − min over the cases: median / max [rad] |",
                  "|---|---:|---|---:|---|---:|"]
        for precision, by_case in worst.items():
            c, k = np.unravel_index(int(np.argmax(by_case)), by_case.shape)
            over = [SEED0 + j for j in np.flatnonzero((by_case >= BOUND).any(axis=0))]
            spread = by_case.max(axis=0) - by_case.min(axis=0)
            lines.append(f"| {LABEL[precision]} | {by_case.max():.3g} | ({SEED0 + k}, {cases[c] or 'nominal'}) | "
                         f"{int(np.sum(by_case >= BOUND))} of {by_case.size} | {', '.join(map(str, over)) or 'none'} | "
                         f"{np.median(spread):.2g} / {spread.max():.2g} |")
    lines.append(END)
    section = "\n".join(lines)
    print(section)
    if not args.quick:
        write_section(DOC, START, END, section)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
