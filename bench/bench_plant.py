"""Build cost of the plant's rigid-body model (issue 12): seconds to build M(q) and the bias C(q, q̇)q̇ + G(q)
of the spatial arm (plant/spatial.py: CRBA and RNEA as IR assignments) for n = 2, 4, 7, 16, against the
planar Lagrange derivation with trigsimp the plant used before issue 12 (tests/planar_lagrange.py) for small
n; the whole simulated plant (RK4 step, outputs, sensors: IR build and C emission) for n = 2, 4, 7; and with
``--commands`` the wall and CPU time of ``simulate --duration 20`` and ``verify`` on the shipped 2-joint spec and
examples/planar4.toml (cold C cache, then warm).

    python bench/bench_plant.py [--lagrange 2,3,4] [--commands]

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
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import sympy as sp

from mrm_codegen.backends.c.printer import emit_c_core
from mrm_codegen.plant import PlantStructure, build_outputs, build_rk4, build_sensors
from mrm_codegen.plant.spatial import crba, rnea, symbolic_arm
from mrm_codegen.symbolic.ir import Builder

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # the pre-issue-12 planar derivation is kept there as a test oracle
import planar_lagrange as rigid_body  # noqa: E402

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


def plant_cost(n: int, level: str) -> tuple[float, float, int]:
    """Seconds to build the plant's IR functions (RK4 step, outputs, sensors) and to emit their C, and the
    assignments of the RK4 step: what a simulate of a new plant structure pays once."""
    ps = PlantStructure(n, level)
    t0 = time.perf_counter()
    fns = {"plant_rk4": build_rk4(ps), "plant_outputs": build_outputs(ps), "plant_sensors": build_sensors(ps)}
    t1 = time.perf_counter()
    for sym, fn in fns.items():
        emit_c_core(fn, sym, "double", static=True)
    return t1 - t0, time.perf_counter() - t1, len(fns["plant_rk4"].body)


def command_cost(argv: list[str], cache: Path) -> tuple[float, float, int]:
    """Wall and CPU (user + system of the child) seconds and the exit code of one ``mrm-codegen`` command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    rc = subprocess.run([sys.executable, "-m", "mrm_codegen", *argv], check=False, capture_output=True,
                        env={**os.environ, "MRM_CODEGEN_CACHE": str(cache)}).returncode
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), rc


def commands_table() -> list[str]:
    lines = ["| spec | n | command | exit | wall, cold C cache (s) | CPU (s) | wall, warm (s) | CPU (s) |",
             "|---|---:|---|---:|---:|---:|---:|---:|"]
    with tempfile.TemporaryDirectory() as tmp:
        for spec, n in (("specs/reference.toml", 2), ("examples/planar4.toml", 4)):
            cache = Path(tmp) / f"cache{n}"
            for name, argv in (("simulate --duration 20", ["simulate", "--duration", "20", "--quiet"]),
                               ("verify", ["verify", "--quiet"])):
                full = [*argv, "--spec", str(ROOT / spec), "--out", str(Path(tmp) / f"{name[:3]}{n}")]
                (w0, c0, rc), (w1, c1, _) = command_cost(full, cache), command_cost(full, cache)
                lines.append(f"| `{spec}` | {n} | `{name}` | {rc} | {w0:.1f} | {c0:.1f} | {w1:.1f} | {c1:.1f} |")
    return lines


def _cpu() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or "unknown"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--lagrange", default="2,3,4", help="n of the planar Lagrange comparison ('' for none)")
    ap.add_argument("--commands", action="store_true", help="also time simulate and verify end to end")
    args = ap.parse_args()
    load0 = os.getloadavg()[0]
    rows = [(n, *spatial_cost(n)) for n in SIZES]
    lag = [(int(n), lagrange_cost(int(n))) for n in args.lagrange.split(",") if n]
    plant = [(n, level, *plant_cost(n, level)) for n in (2, 4, 7) for level in ("P0", "P1")]
    commands = commands_table() if args.commands else []
    load1 = os.getloadavg()[0]
    lines = [START, "## Build cost of the rigid-body model (`bench/bench_plant.py`)", "",
             f"Machine: {_cpu()}, 2 cores shared with other jobs (load average {load0:.2f} at the start, "
             f"{load1:.2f} at the end); SymPy {sp.__version__}. Spatial arm (`plant/spatial.py`): M(q) by CRBA "
             "and C(q, q̇)q̇ + G(q) by RNEA into one IR `Builder`, every link quantity a symbol (25 per link), best "
             "of 3. Planar arm (`tests/planar_lagrange.py`, the plant before issue 12): M, C q̇, G by Lagrange with "
             "`trigsimp`, every parameter a symbol, one run.", "",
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
              "simplification is done, so no step is super-linear in the expression size.", "",
              "The simulated plant (`plant/model.py`: one RK4 step of four right-hand sides with the rotors, the "
              "outputs and the sensors; every link and motor quantity a run-time parameter), built once per plant "
              "structure and emitted once as C per simulate (`simulate/c_loop.py`):", "",
              "| n | level | build IR (s) | emit C (s) | RK4-step assignments |", "|---:|---|---:|---:|---:|"]
    lines += [f"| {n} | {level} | {tb:.2f} | {te:.2f} | {size:,} |" for n, level, tb, te, size in plant]
    if commands:
        lines += ["", "End to end (`--commands`; each command in a fresh process, first with an empty C cache, "
                  "then again with it warm; CPU = user + system of the process, which the machine's other jobs "
                  "do not inflate the way they inflate the wall time):", "", *commands]
    lines += [END]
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
