"""Benchmark of the closed-loop simulation (issue 4): the 80-s experiment through the compiled path vs a
per-step Python loop over the same models, and a batch of 100 seeded collision scenarios on both cores.

    python bench/bench_simulate.py [--quick]

Writes its section of docs/benchmarks.md (between the bench_simulate markers; the rest of the file is
left alone) and prints it. Not a timed test: the machine is shared, so numbers carry the load average.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "benchmarks.md"
START, END = "<!-- bench_simulate:start -->", "<!-- bench_simulate:end -->"


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _gcc() -> str:
    try:
        return subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    except (OSError, IndexError):
        return "gcc ?"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and scenarios (smoke run)")
    args = ap.parse_args()
    os.environ["MRM_CODEGEN_CACHE"] = tempfile.mkdtemp(prefix="mrm-bench-cache-")  # cold compile measured

    import numpy as np

    from mrm_codegen.simulate import metrics
    from mrm_codegen.simulate.c_loop import compiled_loop, library_defaults, run_c
    from mrm_codegen.simulate.python_loop import controller_python, plant_python, run_python
    from mrm_codegen.simulate.scenario import make_scenario
    from mrm_codegen.spec import load_spec

    spec = load_spec(None)
    load0 = os.getloadavg()
    s80 = make_scenario(spec, "proposed")
    t = time.perf_counter()
    compiled_loop(s80.st, s80.ps, s80.method, library_defaults(s80))
    t_compile = time.perf_counter() - t

    reps = 1 if args.quick else 3
    t_c4 = min(_timed(lambda: run_c(s80, log_every=4)) for _ in range(reps))
    t_c1 = min(_timed(lambda: run_c(s80, log_every=1)) for _ in range(reps))

    # per-step Python loop over the same models (generated NumPy controller + the plant evaluated by CasADi's VM)
    controller_python(s80.st, "proposed", "numpy")
    plant_python(s80.ps)
    controller_python(s80.st, "proposed", "symbolic")
    py_dur = 0.5 if args.quick else 2.0
    s_py = make_scenario(spec, "proposed", duration=py_dur)
    t_np = _timed(lambda: run_python([s_py], "numpy", log_every=4)) * (s80.duration / py_dur)
    sym_dur = 0.1 if args.quick else 0.25
    s_sym = make_scenario(spec, "proposed", duration=sym_dur)
    t_sym = _timed(lambda: run_python([s_sym], "symbolic", log_every=4)) * (s80.duration / sym_dur)

    # 100 seeded collision scenarios of 80 s, two worker threads (ctypes releases the GIL)
    n_scen = 10 if args.quick else 100
    scens = [make_scenario(spec, "proposed", seed=1000 + k) for k in range(n_scen)]

    def one(s):
        lg = run_c(s, log_every=4)
        res, _ = metrics.joint_metrics(lg)
        return res["joint1"]["mean_abs_e"], res["joint2"]["mean_abs_e"]

    c0, w0 = time.process_time(), time.perf_counter()
    with ThreadPoolExecutor(max_workers=2) as pool:
        out = list(pool.map(one, scens))
    t_batch, cpu_batch = time.perf_counter() - w0, time.process_time() - c0
    mean_e = np.array(out)
    load1 = os.getloadavg()

    rate = s80.duration / t_c4
    lines = [
        START,
        "## Closed-loop simulation (`bench/bench_simulate.py`)",
        "",
        f"Machine: {_cpu()}, {os.cpu_count()} cores shared with other jobs (load average {load0[0]:.2f} at the "
        f"start, {load1[0]:.2f} at the end); {_gcc()}; Python {sys.version.split()[0]}, NumPy {np.__version__}.",
        f"Experiment: the shipped reference spec, {s80.duration:g} s, controller T = {s80.T * 1e3:g} ms "
        f"({s80.K:,} samples), plant RK4 at {s80.h * 1e6:g} µs ({s80.n_sub} steps per sample, "
        f"{s80.K * s80.n_sub:,} RK4 steps), {len(s80.pulses)} mode-A collisions. Compiled path: plant, sensors, "
        "reference and the ZOH loop printed from the IR by the C backend, the controller the generated library "
        "(flat API `mrm_aci_step`), one shared library, `gcc -O2`, called once per 1-s chunk via ctypes. "
        f"Best of {reps}.",
        "",
        "| path | wall time for the 80-s experiment | × real time | vs per-step Python loop |",
        "|---|---:|---:|---:|",
        f"| compiled, logging at 1 kHz (as the CLI) | {t_c4:.3f} s | {rate:.0f}× | {t_np / t_c4:.0f}× faster |",
        f"| compiled, logging every sample | {t_c1:.3f} s | {s80.duration / t_c1:.0f}× | {t_np / t_c1:.0f}× faster |",
        f"| per-step Python loop, generated NumPy controller + Python plant ({py_dur:g} s measured, scaled) | "
        f"{t_np:.1f} s | {s80.duration / t_np:.2f}× | 1× |",
        f"| per-step Python loop, symbolic controller (Evaluator) + Python plant ({sym_dur:g} s measured, scaled) | "
        f"{t_sym:.0f} s | {s80.duration / t_sym:.3f}× | {t_np / t_sym:.2f}× |",
        "",
        f"One-time cost: emitting and compiling the loop library (cold cache) {t_compile:.1f} s; cached by content "
        "hash afterwards.",
        "",
        f"Batch: {n_scen} seeded collision scenarios (seeds 1000-{999 + n_scen}), each the full {s80.duration:g}-s "
        f"experiment with its metrics, two worker threads: **{t_batch:.1f} s** wall, {cpu_batch:.1f} s CPU "
        f"(CPU/wall = {cpu_batch / t_batch:.2f}; 2 would be both cores fully ours — the other jobs' load "
        f"shares them). Mean |e| over the scenarios: joint 1 "
        f"{mean_e[:, 0].mean():.3g} rad (min {mean_e[:, 0].min():.3g}, max {mean_e[:, 0].max():.3g}), joint 2 "
        f"{mean_e[:, 1].mean():.3g} rad (min {mean_e[:, 1].min():.3g}, max {mean_e[:, 1].max():.3g}).",
        "",
        "Against the goals (issue 4): 80-s experiment < 2 s through the compiled path: "
        f"**{'met' if t_c4 < 2 else 'NOT met'}** ({t_c4:.2f} s, {rate:.0f}× real time, goal ≥ 40×); ≥ 30× faster "
        f"than the per-step Python loop: **{'met' if t_np / t_c4 >= 30 else 'NOT met'}** ({t_np / t_c4:.0f}×); "
        f"100 scenarios < 2 min on both cores: **{'met' if t_batch < 120 and n_scen == 100 else 'NOT met'}** "
        f"({t_batch:.0f} s{' — quick run, 10 scenarios' if n_scen != 100 else ''}).",
        END,
    ]
    section = "\n".join(lines)
    print(section)
    if not args.quick:
        text = DOC.read_text() if DOC.exists() else "# Benchmarks\n"
        if START in text:
            text = re.sub(re.escape(START) + ".*?" + re.escape(END), lambda _: section, text, flags=re.S)
        else:
            text = text.rstrip("\n") + "\n\n" + section + "\n"
        DOC.write_text(text)
    return 0


def _timed(f) -> float:
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


if __name__ == "__main__":
    raise SystemExit(main())
