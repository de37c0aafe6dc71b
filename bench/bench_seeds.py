"""The 100-seed steady |e| check (issue 4 acceptance, issue 11 item 5): the proposed method's 80-s experiment
on collision seeds 1000-1099, with the double and with the float32 generated controller library on the same
double plant; per seed the steady max |e| of the worse joint (t >= 5 s, outside the collision windows,
``simulate/metrics.py``) against the paper's 2e-3 rad.

    python bench/bench_seeds.py [--quick] [--workers 2]

Writes its section of docs/simulation.md (between the bench_seeds markers; the rest of the file is left
alone) and prints it. Not a timed test: 200 runs of 80 s take minutes on two cores.
"""

from __future__ import annotations

import argparse
import re
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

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
    args = ap.parse_args()

    import numpy as np

    from mrm_codegen.simulate import metrics
    from mrm_codegen.simulate.c_loop import run_c
    from mrm_codegen.simulate.scenario import make_scenario
    from mrm_codegen.spec import load_spec

    spec = load_spec(None)
    n_seeds, duration = (10, 20.0) if args.quick else (100, None)
    scens = [make_scenario(spec, "proposed", duration, seed=SEED0 + k) for k in range(n_seeds)]
    rows = {}
    for precision in ("double", "single"):
        def one(s, precision=precision):
            res, _ = metrics.joint_metrics(run_c(s, log_every=4, precision=precision))
            return ([res[j]["steady_max_abs_e"] for j in sorted(res)], [res[j]["mean_abs_e"] for j in sorted(res)])

        t0 = time.perf_counter()
        with ThreadPoolExecutor(max_workers=args.workers) as pool:
            out = list(pool.map(one, scens))
        wall = time.perf_counter() - t0
        steady = np.array([o[0] for o in out]).max(axis=1)  # worse joint per seed
        mean_e = np.array([o[1] for o in out])
        rows[precision] = (steady, mean_e, wall)
        print(f"{precision}: {wall:.0f} s", flush=True)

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
              "each other.",
              END]
    section = "\n".join(lines)
    print(section)
    if not args.quick:
        text = DOC.read_text()
        if START not in text:
            raise SystemExit(f"{DOC}: no {START} marker")
        DOC.write_text(re.sub(re.escape(START) + ".*?" + re.escape(END), lambda _: section, text, flags=re.S))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
