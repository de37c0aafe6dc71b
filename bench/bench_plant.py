"""Build cost of the plant's rigid-body model (issue 12): seconds to build M(q) and the bias C(q, q̇)q̇ + G(q)
of the spatial arm (plant/spatial.py: CRBA and RNEA as IR assignments) for n = 2, 4, 7, 16, against the
planar Lagrange derivation with trigsimp (plant/rigid_body.py) for small n.

    python bench/bench_plant.py [--lagrange 2,3,4]

Every inertial and geometric quantity of the spatial arm is a symbol (a run-time parameter, as in the plant's
params port: 9 rotation, 3 translation, 3 axis, 1 mass, 3 centre of mass, 6 inertia entries per link), so the
cost is that of the structure, not of numbers folding away. Writes its section of docs/benchmarks.md (between
the bench_plant markers; the rest of the file is left alone) and prints it. Not a timed test.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import time
from pathlib import Path

import sympy as sp

from mrm_codegen.plant import rigid_body
from mrm_codegen.plant.spatial import crba, rnea, symbolic_arm
from mrm_codegen.symbolic.ir import Builder

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "benchmarks.md"
START, END = "<!-- bench_plant:start -->", "<!-- bench_plant:end -->"
SIZES = (2, 4, 7, 16)


def spatial_cost(n: int, rounds: int = 3) -> tuple[float, int]:
    best, size = float("inf"), 0
    for _ in range(rounds):
        arm = symbolic_arm(n)
        q, qd = sp.symbols(f"q0:{n}", real=True), sp.symbols(f"qd0:{n}", real=True)
        t0 = time.perf_counter()
        b = Builder()
        crba(b, arm, q)
        rnea(b, arm, q, qd, None, tag="bias")
        best, size = min(best, time.perf_counter() - t0), len(b.body)
    return best, size


def lagrange_cost(n: int) -> float:
    q, qd = sp.symbols(f"q0:{n}", real=True), sp.symbols(f"qd0:{n}", real=True)
    links = rigid_body.LinkSymbols(*(sp.symbols(f"{k}0:{n}", positive=True) for k in "lmcI"), g_perp=sp.Symbol("g"))
    t0 = time.perf_counter()
    M = rigid_body.mass_matrix(q, links)
    rigid_body.coriolis_vector(q, qd, M)
    rigid_body.gravity_vector(q, links)
    return time.perf_counter() - t0


def _cpu() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--lagrange", default="2,3,4", help="n of the planar Lagrange comparison ('' for none)")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    rows = [(n, *spatial_cost(n)) for n in SIZES]
    lag = [(int(n), lagrange_cost(int(n))) for n in args.lagrange.split(",") if n]
    load1 = os.getloadavg()[0]
    lines = [START, "## Build cost of the rigid-body model (`bench/bench_plant.py`)", "",
             f"Machine: {_cpu()}, 2 cores shared with other jobs (load average {load0:.2f} at the start, "
             f"{load1:.2f} at the end); SymPy {sp.__version__}. Spatial arm (`plant/spatial.py`): M(q) by CRBA "
             "and C(q, q̇)q̇ + G(q) by RNEA into one IR `Builder`, every link quantity a symbol (25 per link), best "
             "of 3. Planar arm (`plant/rigid_body.py`, today's plant): M, C q̇, G by Lagrange with `trigsimp`, "
             "every parameter a symbol, one run.", "",
             "| n | spatial: build M + bias (s) | IR assignments | s per n | s per n² | planar Lagrange (s) |",
             "|---:|---:|---:|---:|---:|---:|"]
    lag_d, spatial = dict(lag), {n: (t, size) for n, t, size in rows}
    for n in sorted(set(spatial) | set(lag_d)):
        lg = f"{lag_d[n]:.2f}" if n in lag_d else "—"
        if n in spatial:
            t, size = spatial[n]
            lines.append(f"| {n} | {t:.3f} | {size:,} | {t / n:.4f} | {t / n**2:.4f} | {lg} |")
        else:
            lines.append(f"| {n} | — | — | — | — | {lg} |")
    t2, t16 = rows[0][1], rows[-1][1]
    lines += ["", f"From n = 2 to 16 (8×) the spatial build grows {t16 / t2:.1f}× (linear would be 8×, quadratic "
              "64×): RNEA is O(n) and CRBA O(n²) assignments (the inward carry of each column), each of bounded "
              "size because every link quantity is named once and later links refer to it by symbol. No "
              "simplification is done, so no step is super-linear in the expression size.", END]
    text = "\n".join(lines) + "\n"
    doc = DOC.read_text()
    if START in doc:
        doc = re.sub(re.escape(START) + ".*?" + re.escape(END) + "\n?", lambda _: text, doc, flags=re.S)
    else:
        doc = doc.rstrip("\n") + "\n\n" + text
    DOC.write_text(doc)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
