"""Benchmark of the generated controller step (issue 3, Performance). Not a test; writes docs/benchmarks.md.

Side by side, in one run, for the default 2-joint spec:

- the generated C step: ``mrm_step_eval`` (the code), ``mrm_step`` (CasADi ABI), ``mrm_aci_step`` (flat
  API with its input/parameter/result checks): ns/step over >= 1e6 calls and callgrind instructions/step;
- CasADi's own ``CodeGenerator`` output of the same symbolic step (``to_casadi`` of the same IR), with
  default options, and with the SX function's ``cse`` option on;
- the floor: a loop doing only the step's exp/tan/atan calls (counts from the schedule);
- one NumPy call of the generated module per step (and per controller in a batch of 1000);
- generation time and C size for n = 2, 4, 7, 16 joints;
- the float32 step on the host and on the Cortex-M4F (QEMU), libm/newlib against ``--math kernels``
  (``bench/step_f32.py``).

Usage: ``python bench/bench_step.py [--calls N] [--out docs/benchmarks.md] [--skip-scaling]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import step_f32  # noqa: E402  (bench/, beside this script)

from mrm_codegen.generate import build_files  # noqa: E402
from mrm_codegen.pipeline.build import build_functions  # noqa: E402
from mrm_codegen.pipeline.inputs import n_draws, physical_inputs  # noqa: E402
from mrm_codegen.spec import load_spec, shipped_spec_path  # noqa: E402
from mrm_codegen.validation import spec_with_joints  # noqa: E402

CFLAGS = ["-std=c99", "-O2"]


def _c_array(name: str, values: np.ndarray) -> str:
    return f"static double {name}[{len(values)}] = {{{', '.join(repr(float(v)) for v in values)}}};"


def harness(step, x: list[np.ndarray], calls_by_name: dict[str, int]) -> str:
    """bench.c: every variant on the same inputs; meas[0] moves by 1e-9 rad each call (no hoisting)."""
    state, meas, ref, params = x
    n_out = [p.size for p in step.outputs]
    lines = ['#define _POSIX_C_SOURCE 199309L', '#include <math.h>', '#include <stdio.h>', '#include <stdlib.h>',
             '#include <string.h>',
             '#include <time.h>', '#include "mrm_aci.h"', "",
             "int casadi_step(const double** arg, double** res, long long int* iw, double* w, int mem);",
             "int casadi_step_cse(const double** arg, double** res, long long int* iw, double* w, int mem);",
             "int casadi_step_work(long long int*, long long int*, long long int*, long long int*);",
             "int casadi_step_cse_work(long long int*, long long int*, long long int*, long long int*);", "",
             _c_array("state0", state), _c_array("meas0", meas), _c_array("ref0", ref), _c_array("params0", params),
             f"static double u[{n_out[0]}], nxt[{n_out[1]}], diag[{n_out[2]}];",
             "static double wbuf[100000];", "static long long int iwbuf[1000];", "volatile double sink;", ""]
    # the floor: the step's elementary-function calls on representative arguments
    floor = ["__attribute__((noinline)) static double floor_once(double d)", "{", "    double s = 0.0;"]
    for k in range(calls_by_name.get("exp", 0)):
        floor.append(f"    s += exp(-{0.05 + 0.07 * k:.3f} - d);")
    for k in range(calls_by_name.get("tan", 0)):
        floor.append(f"    s += tan({0.3 + 0.1 * k:.2f} + d);")
    for k in range(calls_by_name.get("atan", 0)):
        floor.append(f"    s += atan({2.0 + 0.5 * k:.2f} + d);")
    floor += ["    return s;", "}", ""]
    lines += floor
    lines += [
        "int main(int argc, char** argv)",
        "{",
        "    const char* mode = argv[1];",
        "    long n = atol(argv[2]);",
        "    long k;",
        "    struct timespec t0, t1;",
        "    mrm_params P; mrm_state S; mrm_meas M; mrm_ref R; mrm_output O;",
        "    mrm_prepared Q;",
        "    double m0;",
        "    const double* arg[4];",
        "    double* res[3];",
        "    double acc = 0.0;",
        "    (void)argc;",
        "    memcpy(P.v, params0, sizeof params0); memcpy(S.v, state0, sizeof state0);",
        "    memcpy(M.v, meas0, sizeof meas0); memcpy(R.v, ref0, sizeof ref0);",
        "    if (mrm_aci_prepare(&P, &Q) != MRM_OK) { return 1; }",
        "    arg[0] = state0; arg[1] = meas0; arg[2] = ref0; arg[3] = params0;",
        "    res[0] = u; res[1] = nxt; res[2] = diag;",
        "    m0 = meas0[0];",
        "    clock_gettime(CLOCK_MONOTONIC, &t0);",
        "    for (k = 0; k < n; ++k) {",
        "        const double d = (double)(k & 1023) * 1e-9;",
        "        meas0[0] = m0 + d;",
        "        M.v[0] = m0 + d;",
        '        if (mode[0] == \'e\' || mode[0] == \'k\') { '
        'mrm_step_eval(state0, meas0, ref0, params0, u, nxt, diag); acc += u[0]; }',
        '        else if (mode[0] == \'a\') { mrm_step(arg, res, iwbuf, wbuf, 0); acc += u[0]; }',
        '        else if (mode[0] == \'f\' || mode[0] == \'g\') { (void)mrm_aci_step(&P, &S, &M, &R, &O); '
        'acc += O.v[0]; memcpy(S.v, state0, sizeof state0); }',
        # the prepared step (issue 15 item 3): its flat API, its eval core, and prepare itself
        '        else if (mode[0] == \'p\') { (void)mrm_aci_step_prepared(&P, &Q, &S, &M, &R, &O); '
        'acc += O.v[0]; memcpy(S.v, state0, sizeof state0); }',
        '        else if (mode[0] == \'q\') { '
        'mrm_step_prepared_eval(state0, meas0, ref0, params0, Q.values.v, u, nxt, diag); acc += u[0]; }',
        '        else if (mode[0] == \'r\') { P.v[0] = params0[0] + d * 1e-9; (void)mrm_aci_prepare(&P, &Q); '
        'acc += Q.values.v[0]; }',
        '        else if (mode[0] == \'c\') { casadi_step(arg, res, iwbuf, wbuf, 0); acc += u[0]; }',
        '        else if (mode[0] == \'C\') { casadi_step_cse(arg, res, iwbuf, wbuf, 0); acc += u[0]; }',
        '        else { acc += floor_once(d); }',
        "    }",
        "    clock_gettime(CLOCK_MONOTONIC, &t1);",
        "    sink = acc;",
        '    printf("%.3f\\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)n);',
        "    return 0;",
        "}",
        "",
    ]
    return "\n".join(lines)


# mode letter -> (label, function whose inclusive cost callgrind counts)
MODES = {
    "e": ("generated C, mrm_step_eval", "mrm_step_eval"),
    "k": ("generated C `--math kernels`, mrm_step_eval", "mrm_step_eval"),
    "a": ("generated C, CasADi ABI mrm_step", "mrm_step"),
    "f": ("generated C, flat API mrm_aci_step (checks + state copy)", "mrm_aci_step"),
    "g": ("generated C `--math kernels`, flat API mrm_aci_step", "mrm_aci_step"),
    "q": ("kernels + prepare, mrm_step_prepared_eval (eval core, no checks)", "mrm_step_prepared_eval"),
    "p": ("kernels + prepare, flat API mrm_aci_step_prepared (checksum, checks, state copy)",
          "mrm_aci_step_prepared"),
    "r": ("kernels + prepare: mrm_aci_prepare itself (once per change of params)", "mrm_aci_prepare"),
    "c": ("CasADi CodeGenerator, default options", "casadi_step"),
    "C": ("CasADi CodeGenerator, SX option cse=True", "casadi_step_cse"),
    "x": ("floor: the step's exp/tan/atan calls only", "floor_once"),
}


#: the modes run on the `--math kernels` library
KERNEL_MODES = "kgqpr"


def build(work: Path, step, x, calls: dict[str, int], flags: list[str], tag: str) -> Path:
    import casadi as ca

    from mrm_codegen.backends.casadi import to_casadi

    if not (work / "casadi_step.c").exists():
        f = to_casadi(step)
        f_named = ca.Function("casadi_step", f.sx_in(), f.call(f.sx_in()), f.name_in(), f.name_out())
        f_cse = ca.Function("casadi_step_cse", f.sx_in(), f.call(f.sx_in()), f.name_in(), f.name_out(),
                            {"cse": True})
        for fun in (f_named, f_cse):
            cg = ca.CodeGenerator(f"{fun.name()}.c")  # default options
            cg.add(fun)
            cg.generate(str(work) + os.sep)
        (work / "bench.c").write_text(harness(step, x, calls))
    exe = work / f"bench_{tag}"
    srcs = [work / "bench.c", work / "mrm_aci.c", work / "casadi_step.c", work / "casadi_step_cse.c"]
    subprocess.run(["gcc", *flags, f"-I{work}", *map(str, srcs), "-o", str(exe), "-lm"], check=True)
    return exe


def ns_per_step(exe: Path, mode: str, calls: int, repeats: int = 3) -> float:
    best = float("inf")
    for _ in range(repeats):
        out = subprocess.run([str(exe), mode, str(calls)], capture_output=True, text=True, check=True)
        best = min(best, float(out.stdout.strip()))
    return best


def ir_per_step(exe: Path, mode: str, fn: str, calls: int = 2000) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cg.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", f"--toggle-collect={fn}",
                        str(exe), mode, str(calls)], capture_output=True, text=True, check=True)
        m = re.search(r"^summary:\s*(\d+)", out.read_text(), re.M)
        return int(m.group(1)) / calls


def numpy_timing(x: list[np.ndarray]) -> tuple[float, float]:
    mod = types.ModuleType("mrm_aci_np")
    p = ROOT / "generated" / "numpy" / "mrm_aci.py"
    exec(compile(p.read_text(), str(p), "exec"), mod.__dict__)
    f = mod.mrm_step
    n = 2000
    f(*x)
    t = time.perf_counter()
    for _ in range(n):
        f(*x)
    single = (time.perf_counter() - t) / n
    xb = [np.broadcast_to(a, (1000, a.size)).copy() for a in x]
    f(*xb)
    t = time.perf_counter()
    for _ in range(20):
        f(*xb)
    batch = (time.perf_counter() - t) / 20 / 1000
    return single, batch


def step_cost(files: dict[str, bytes], spec, step, work: Path) -> tuple[float, float]:
    """Ir/step (callgrind, 500 calls) and ns/step (best of 3 x 100,000 calls) of mrm_step_eval at -O2."""
    work.mkdir()
    for name in ("mrm_aci.c", "mrm_aci.h"):
        (work / name).write_bytes(files[f"c/{name}"])
    x = [a[0] for a in physical_inputs(step, spec, np.random.default_rng(1).random((1, n_draws(step))))]
    arrays = "\n".join(_c_array(f"a{k}", v) for k, v in enumerate(x))
    sizes = [p.size for p in step.outputs]
    (work / "h.c").write_text(
        "#define _POSIX_C_SOURCE 199309L\n#include <stdio.h>\n#include <stdlib.h>\n#include <time.h>\n"
        f'#include "mrm_aci.h"\n{arrays}\nstatic double o0[{sizes[0]}], o1[{sizes[1]}], o2[{sizes[2]}];\n'
        "volatile double sink;\nint main(int argc, char** argv) { long k, n = atol(argv[1]); double acc = 0.0;"
        " const double m0 = a1[0]; struct timespec t0, t1; (void)argc;"
        " clock_gettime(CLOCK_MONOTONIC, &t0);"
        " for (k = 0; k < n; ++k) { a1[0] = m0 + (double)(k & 1023) * 1e-9;"
        " mrm_step_eval(a0, a1, a2, a3, o0, o1, o2); acc += o0[0]; }"
        " clock_gettime(CLOCK_MONOTONIC, &t1); sink = acc;"
        ' printf("%.3f\\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)n); return 0; }\n')
    exe = work / "h"
    subprocess.run(["gcc", *CFLAGS, f"-I{work}", str(work / "h.c"), str(work / "mrm_aci.c"), "-o", str(exe), "-lm"],
                   check=True)
    best = min(float(subprocess.run([str(exe), "100000"], capture_output=True, text=True, check=True).stdout)
               for _ in range(3))
    out = work / "cg.out"
    subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", "--toggle-collect=mrm_step_eval",
                    str(exe), "500"], capture_output=True, check=True)
    ir = int(re.search(r"^summary:\s*(\d+)", out.read_text(), re.M).group(1)) / 500
    return ir, best


def scaling(ns: list[int]) -> list[dict]:
    """Generation time (IR build / lowering + printing + budgets, in-process) and C size per n."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in ns:
            path = Path(tmp) / f"n{n}.toml"
            path.write_text(spec_with_joints(n))
            spec = load_spec(path)
            t0 = time.perf_counter()
            step, init, comps = build_functions(spec)
            t_ir = time.perf_counter() - t0
            t1 = time.perf_counter()  # the rest: the pipeline's cache hands build_files the functions just built
            files = build_files(spec, path, "both", shipped=False)
            t_rest = time.perf_counter() - t1
            c = files["c/mrm_aci.c"]
            ir, ns = step_cost(files, spec, step, Path(tmp) / f"n{n}")
            body = c.decode()
            a = body.index("void mrm_step_eval(")
            stmts = body[a:body.index("\n}\n", a)].count(";")
            rows.append({"n": n, "ir_s": t_ir, "rest_s": t_rest, "total_s": t_ir + t_rest, "c_bytes": len(c),
                         "step_ir": ir, "step_ns": ns,
                         "c_lines": body.count("\n"), "step_statements": stmts, "ir_assignments": len(step.body)})
    return rows


#: the 1-minute load average when the run started (the machine is shared: ns are only comparable at low load)
LOAD_AT_START = os.getloadavg()[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=1_000_000)
    ap.add_argument("--out", default=str(ROOT / "docs" / "benchmarks.md"))
    ap.add_argument("--skip-scaling", action="store_true")
    args = ap.parse_args()

    spec = load_spec(None)
    step, init, comps = build_functions(spec)
    manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    calls = next(f for f in manifest["functions"] if f["name"] == "step")["transcendental_calls"]
    rng = np.random.default_rng(1)
    x = [a[0] for a in physical_inputs(step, spec, rng.random((1, n_draws(step))))]
    results: dict[str, dict] = {}
    with tempfile.TemporaryDirectory(prefix="mrm-bench-") as tmp:
        work = Path(tmp)
        for f in ("mrm_aci.c", "mrm_aci.h"):
            shutil.copy(ROOT / "generated" / "c" / f, work / f)
        variants = {"O2": CFLAGS, "O3-native": ["-std=c99", "-O3", "-march=native"]}
        exes = {tag: build(work, step, x, calls, flags, tag) for tag, flags in variants.items()}
        # the same harness over the `--math kernels` library (mode k): its own build folder
        kwork = work / "kernels"
        kwork.mkdir()
        kfiles = build_files(spec, shipped_spec_path(), "double", shipped=True, math="kernels")
        for f in ("mrm_aci.c", "mrm_aci.h"):
            (kwork / f).write_bytes(kfiles[f"c/{f}"])
        kexes = {tag: build(kwork, step, x, calls, flags, tag) for tag, flags in variants.items()}

        def exe_for(mode: str, tag: str) -> Path:
            return (kexes if mode in KERNEL_MODES else exes)[tag]
        for mode, (label, fn) in MODES.items():
            results[mode] = {"label": label, "ir": ir_per_step(exe_for(mode, "O2"), mode, fn)}
        # interleaved rounds (the machine is shared): best of 3 rounds per variant
        for _ in range(3):
            for tag in exes:
                for mode in MODES:
                    t = ns_per_step(exe_for(mode, tag), mode, args.calls, repeats=1)
                    results[mode][f"ns_{tag}"] = min(results[mode].get(f"ns_{tag}", float("inf")), t)
        for tag in exes:
            for r in results.values():
                print(f"{tag:10s} {r['label']:60s} {r[f'ns_{tag}']:9.1f} ns  {r['ir']:8.0f} Ir", flush=True)
        kf32 = build_files(spec, shipped_spec_path(), "single", shipped=True, math="kernels")
        f32 = step_f32.host_float32(step, x, calls, kf32["c/mrm_aci_f32.c"], work / "f32", args.calls)
        kdir = work / "kernels-f32"
        kdir.mkdir()
        for f in ("mrm_aci_f32.c", "mrm_aci_f32.h"):
            (kdir / f).write_bytes(kf32[f"c/{f}"])
        m4f = step_f32.m4f_counts(spec, step, kdir, work)
        print(f32, {k: v["instructions_mean"] for k, v in m4f.items()}, flush=True)
    np_single, np_batch = numpy_timing(x)
    print(f"NumPy: {np_single * 1e6:.1f} us per call, {np_batch * 1e9:.0f} ns per controller in a batch of 1000")
    rows = [] if args.skip_scaling else scaling([2, 4, 7, 16])
    for r in rows:
        print(r)
    write_report(Path(args.out), results, calls, np_single, np_batch, rows, args.calls,
                 step_f32.kernels_section(results, f32, m4f, calls))
    return 0


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def write_report(path: Path, res: dict, calls: dict, np_single: float, np_batch: float, rows: list[dict],
                 n_calls: int, kernels: list[str]) -> None:
    gcc = subprocess.run(["gcc", "--version"], capture_output=True, text=True).stdout.splitlines()[0]
    ours, cas, cas_cse, floor = res["e"], res["c"], res["C"], res["x"]
    L = ["# Benchmarks: the generated controller step", "",
         "Written by `python bench/bench_step.py` (not a timed test). Machine: "
         f"{_cpu()}, {os.cpu_count()} cores shared with other jobs (load average {LOAD_AT_START:.2f} at the "
         f"start, {os.getloadavg()[0]:.2f} at the end); {gcc}; glibc libm.",
         f"Spec: the default `specs/reference.toml` (n = 2, N_h = 9, N_c = 5). Timings: best of 3 interleaved "
         f"rounds of {n_calls:,} calls each (one input element changing every call; the machine is shared, so "
         "differences under ~10 % in ns are noise: compare instructions); instructions: `valgrind "
         "--tool=callgrind --toggle-collect=<function>` (inclusive: libm calls counted), 2,000 calls.",
         "", "## One 2-joint step", "",
         "| variant | ns/step (-O2) | ns/step (-O3 -march=native) | instructions/step (-O2) |",
         "|---|---:|---:|---:|"]
    for r in res.values():
        L.append(f"| {r['label']} | {r['ns_O2']:.1f} | {r['ns_O3-native']:.1f} | {r['ir']:,.0f} |")
    L += [f"| NumPy `mrm_step`, one call per step | {np_single * 1e9:,.0f} | | |",
          f"| NumPy `mrm_step`, per controller in a batch of 1000 | {np_batch * 1e9:,.0f} | | |", ""]
    calls_txt = ", ".join(f"{v} {k}" for k, v in calls.items())
    L += ["Ratios (instructions, -O2): generated / CasADi default = "
          f"{ours['ir'] / cas['ir']:.2f}, generated / CasADi cse = {ours['ir'] / cas_cse['ir']:.2f}, "
          f"generated / floor = {ours['ir'] / floor['ir']:.2f}. Time: generated / CasADi default = "
          f"{ours['ns_O2'] / cas['ns_O2']:.2f}, generated / floor = {ours['ns_O2'] / floor['ns_O2']:.2f}.", "",
          f"The floor is a loop doing only the step's elementary-function calls ({calls_txt}; the "
          "schedule's count, which `tests/backends/test_codegen_c.py` pins to the number of distinct calls in the "
          "IR) on representative arguments.", ""]
    L += kernels
    L += _prepared_section(res, cas)
    ir_goal = ours["ir"] <= cas["ir"]
    floor_goal = ours["ir"] <= 1.3 * floor["ir"]
    arith = ours["ir"] - floor["ir"]
    L += ["## Against the goals", "",
          f"- **Generated step <= 1.0x CasADi's generated code: {'met' if ir_goal else 'NOT met'}** "
          f"({ours['ir']:,.0f} vs {cas['ir']:,.0f} instructions, {ours['ir'] / cas['ir']:.2f}x; "
          f"{ours['ns_O2']:.0f} vs {cas['ns_O2']:.0f} ns at -O2). What gets it there (all in "
          "`mrm_codegen/backends`): inputs are read right before their first use and every value is computed "
          "right before it is first needed (`schedule._demand_order`), and the library's `_eval` stores each "
          "output as soon as it is known. Every libm call clobbers all 16 xmm registers, so a value live "
          "across one of the 44 calls costs a spill and a reload: these three orderings took the step from "
          "5,202 instructions (IR order, all loads first, all stores last) to the figure above. "
          "CasADi's `cse` option changes nothing here because the IR already "
          "shares every subexpression (the `cse` column equals the default one).",
          f"- **Generated step <= 1.3x the floor: {'met' if floor_goal else 'NOT met'}** "
          f"({ours['ir'] / floor['ir']:.2f}x; CasADi's code is {cas['ir'] / floor['ir']:.2f}x). The floor is "
          f"{floor['ir']:,.0f} instructions of libm; the remaining {arith:,.0f} are the law's arithmetic "
          "(per joint: 9 identifier and 9 critic Gaussians with their derivatives, RISE, (42) with the "
          "projection, (57) with its normalisation, both actors, the filters; plus the loads of 227 inputs "
          "and 98 stores). 1.3x would leave about 780 instructions for all of it, fewer than the multiplications "
          "the law needs; the goal was set on a smaller prototype law (anchors Part 3: 24 exp, 2 sin, 2 cos). "
          "The parameter-only work done every step (2 atan = about 230 instructions, ~30 reciprocals, the "
          "filter coefficients) is cached by the prepared step (above), whose checksum refuses a cache that "
          "went stale when a gain was changed in the struct.",
          f"- The flat API costs {res['f']['ir'] - ours['ir']:,.0f} instructions more than `_eval`: the "
          "finiteness checks of 227 inputs and 98 outputs (branch-free, ~2 instructions per element), the "
          "divisor-parameter checks, and the state copy that lets a failed step hold the state.",
          "- **-O3 -march=native trap** (anchors Part 3): before the fix, gcc vectorised the step into "
          "ymm16-31 on this AVX-512 host, which `vzeroupper` does not clean, and every call into glibc's "
          "SSE-encoded exp wrapper stalled: 2,600-3,800 ns per step instead of 310 (callgrind cannot see it). "
          "The generated sources now carry `#pragma GCC target(\"no-avx512f\")` (gcc on x86 only), which gives "
          "the -O3 -march=native column above; clang was not affected.", ""]
    if not rows:  # --skip-scaling: the table of the last run that measured it, marked as such
        L += _kept_scaling_section(path)
    if rows:
        L += [SCALING_HEADING, "",
              "In-process `build_files` (both precisions, NumPy, manifest with error budgets). \"IR\" is "
              "building the symbolic step/init/components (`mrm_codegen.symbolic`), \"rest\" is lowering, CSE, "
              "printing and the error budgets (`mrm_codegen.backends`, `generate`).", "",
              "| n | IR (s) | rest (s) | total (s) | IR assignments (step) | statements in `mrm_step_eval` | "
              "mrm_aci.c bytes | lines | step Ir | step ns |",
              "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for r in rows:
            L.append(f"| {r['n']} | {r['ir_s']:.1f} | {r['rest_s']:.1f} | {r['total_s']:.1f} | "
                     f"{r['ir_assignments']:,} | {r['step_statements']:,} | {r['c_bytes']:,} | {r['c_lines']:,} | "
                     f"{r['step_ir']:,.0f} | {r['step_ns']:,.0f} |")
        L += ["",
              "Growth: the IR grows linearly (about 100-113 assignments per joint), but the arithmetic does not: "
              "with A2 (`id_reference_inputs`) joint i's identifier sees the reference of all lower joints, so "
              "its 9 Gaussians have 2i+1 inputs and its RBF centres (N_h (2i+1) parameters) are read every step. "
              "Loads, distance computations and instructions per step therefore grow like n^2 for large n; per "
              "unit of model size (IR assignment, or parameter) the cost is flat. Most of the generation time is "
              "building the symbolic step (SymPy differentiation of the (2i+1)-input Gaussians in "
              "`controller._identifier_basis`); n = 16 stays well under the 60 s limit.", ""]
    _replace_block(path, "\n".join(L) + "\n")


SCALING_HEADING = "## Generation time and C size vs number of joints"
KEPT_NOTE = ("The scaling table above is kept from the last run that measured it (`--skip-scaling` since); "
             "instructions do not depend on the machine's load, times do.")


def _kept_scaling_section(path: Path) -> list[str]:
    """The scaling section of the current block of ``path`` (without an older kept-note), then the note."""
    old = path.read_text() if path.exists() else ""
    if SCALING_HEADING not in old or END not in old:
        return []
    section = old[old.index(SCALING_HEADING):old.index(END)].rstrip("\n").split("\n")
    section = [ln for ln in section if not ln.startswith(("This table is kept", KEPT_NOTE))]
    section = [ln for k, ln in enumerate(section) if ln or (k and section[k - 1])]  # no double blank line
    return [*section, "", KEPT_NOTE, ""]


def _prepared_section(res: dict, cas: dict) -> list[str]:
    """The `kernels + prepare` rows against issue 15's goal (0.65x CasADi's instructions)."""
    kern, kflat, core, flat, prep = res["k"], res["g"], res["q"], res["p"], res["r"]
    goal = 0.65 * cas["ir"]
    met = core["ir"] <= goal
    return ["## `--math kernels` + prepare (issue 15 item 3)", "",
            f"- **Host double step <= 0.65x CasADi's instructions, with prepare: {'met' if met else 'NOT met'}** "
            f"(eval core `mrm_step_prepared_eval` {core['ir']:,.0f} vs {cas['ir']:,.0f}, "
            f"{core['ir'] / cas['ir']:.2f}x; the goal is {goal:,.0f}"
            + ("" if met else f", missed by {core['ir'] - goal:,.0f} instructions") + "). "
            f"Hoisting the params-only values saves {kern['ir'] - core['ir']:,.0f} instructions of the kernels "
            f"step ({kern['ir']:,.0f}): the 2 atan calls, the reciprocals and the filter coefficients "
            "(`backends/prepare.py`; 51 values, docs/embedded.md \"The prepared step\").",
            f"- Flat API: `mrm_aci_step_prepared` {flat['ir']:,.0f} against `mrm_aci_step` {kflat['ir']:,.0f} "
            f"(same kernels): its checks cost {flat['ir'] - core['ir']:,.0f} over the core, those of "
            f"`mrm_aci_step` {kflat['ir'] - kern['ir']:,.0f} (the checksum of the params replaces check_params). "
            f"`mrm_aci_prepare` itself: {prep['ir']:,.0f} instructions, once per change of params.",
            "- What remains in the core: the 40 exp and 2 tan kernel calls (about 40 and 60 instructions each, "
            "docs/accuracy.md) and the law's arithmetic with its loads and stores (the identifier and critic "
            "Gaussians, (42), (57), the actors); the prepared values are 51 loads from the prepared struct "
            "instead of their computation. Shared exponentials would take about 300 instructions more but widen "
            "131 of the manifest's budgets (docs/accuracy.md, \"Shared exponentials\"), so they are not used.",
            ""]


BEGIN = "<!-- bench/bench_step.py: begin (this block is rewritten by the script; other sections are kept) -->\n"
END = "<!-- bench/bench_step.py: end -->\n"


def _replace_block(path: Path, text: str) -> None:
    """Rewrite this script's block of ``path`` only (other benchmarks write their own sections)."""
    old = path.read_text() if path.exists() else ""
    block = BEGIN + text + END
    if BEGIN in old and END in old:
        new = old[:old.index(BEGIN)] + block + old[old.index(END) + len(END):]
    else:
        new = block + ("\n" + old if old else "")
    path.write_text(new)


if __name__ == "__main__":
    raise SystemExit(main())
