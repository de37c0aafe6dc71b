"""The float32 and Cortex-M4F rows of ``bench/bench_step.py`` (issue 15, item 4). Not a test.

- host float32: the generated ``mrm_f32_step_eval`` with libm (the committed ``generated/c``) and with
  ``--math kernels``, CasADi's ``CodeGenerator`` of the same step with ``casadi_real`` = float, and the floor
  (the step's expf/tanf/atanf calls only): callgrind instructions/step and ns/step, as for double;
- the M4F: instructions per ``aci_step`` of the float32 firmware on QEMU (exact count,
  ``mrm_codegen/backends/resources.py``), newlib against ``--math kernels``, with where the kernel step's
  instructions go.
"""

from __future__ import annotations

import os
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CFLAGS = ["-std=c99", "-O2"]


def _f32_array(name: str, values: np.ndarray) -> str:
    return f"static float {name}[{len(values)}] = {{{', '.join(repr(float(np.float32(v))) + 'F' for v in values)}}};"


def _harness(step, x: list[np.ndarray], calls: dict[str, int]) -> str:
    """bench_f32.c: modes e (the library linked in), c (CasADi float), x (the floor); meas[0] moves each call."""
    state, meas, ref, params = x
    n_out = [p.size for p in step.outputs]
    floor = [f"    s += expf(-{0.05 + 0.07 * k:.3f}F - d);" for k in range(calls.get("exp", 0))]
    floor += [f"    s += tanf({0.3 + 0.1 * k:.2f}F + d);" for k in range(calls.get("tan", 0))]
    floor += [f"    s += atanf({2.0 + 0.5 * k:.2f}F + d);" for k in range(calls.get("atan", 0))]
    return "\n".join([
        "#define _POSIX_C_SOURCE 199309L", "#include <math.h>", "#include <stdio.h>", "#include <stdlib.h>",
        "#include <time.h>", '#include "mrm_aci_f32.h"', "",
        "int casadi_step_f32(const float** arg, float** res, long long int* iw, float* w, int mem);", "",
        _f32_array("state0", state), _f32_array("meas0", meas), _f32_array("ref0", ref), _f32_array("params0", params),
        f"static float u[{n_out[0]}], nxt[{n_out[1]}], diag[{n_out[2]}];",
        "static float wbuf[100000];", "static long long int iwbuf[1000];", "volatile float sink;", "",
        "__attribute__((noinline)) static float floor_f32(float d)", "{", "    float s = 0.0F;", *floor,
        "    return s;", "}", "",
        "int main(int argc, char** argv)", "{", "    const char mode = argv[1][0];", "    long n = atol(argv[2]);",
        "    long k;", "    struct timespec t0, t1;", "    const float m0 = meas0[0];",
        "    const float* arg[4] = {state0, meas0, ref0, params0};", "    float* res[3] = {u, nxt, diag};",
        "    float acc = 0.0F;", "    (void)argc;", "    clock_gettime(CLOCK_MONOTONIC, &t0);",
        "    for (k = 0; k < n; ++k) {", "        const float d = (float)(k & 1023) * 1e-7F;",
        "        meas0[0] = m0 + d;",
        "        if (mode == 'e') { mrm_f32_step_eval(state0, meas0, ref0, params0, u, nxt, diag); acc += u[0]; }",
        "        else if (mode == 'c') { casadi_step_f32(arg, res, iwbuf, wbuf, 0); acc += u[0]; }",
        "        else { acc += floor_f32(d); }", "    }", "    clock_gettime(CLOCK_MONOTONIC, &t1);", "    sink = acc;",
        '    printf("%.3f\\n", ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / (double)n);',
        "    return 0;", "}", ""])


def _ir(exe: Path, mode: str, fn: str, calls: int = 2000) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "cg.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", f"--toggle-collect={fn}",
                        str(exe), mode, str(calls)], capture_output=True, text=True, check=True)
        return int(re.search(r"^summary:\s*(\d+)", out.read_text(), re.M).group(1)) / calls


def _ns(exe: Path, mode: str, calls: int) -> float:
    return min(float(subprocess.run([str(exe), mode, str(calls)], capture_output=True, text=True,
                                    check=True).stdout) for _ in range(3))


def host_float32(step, x: list[np.ndarray], calls: dict[str, int], kernels_c: bytes, work: Path,
                 n_calls: int) -> dict[str, dict]:
    """label → {"ir", "ns"} of the float32 variants (-O2)."""
    import casadi as ca

    from mrm_codegen.backends.casadi import to_casadi

    work.mkdir(parents=True, exist_ok=True)
    f = to_casadi(step)
    fun = ca.Function("casadi_step_f32", f.sx_in(), f.call(f.sx_in()), f.name_in(), f.name_out())
    cg = ca.CodeGenerator("casadi_step_f32.c", {"casadi_real": "float"})
    cg.add(fun)
    cg.generate(str(work) + os.sep)
    (work / "bench_f32.c").write_text(_harness(step, x, calls))
    (work / "mrm_aci_f32.h").write_bytes((ROOT / "generated" / "c" / "mrm_aci_f32.h").read_bytes())
    exes = {}
    for math, src in (("libm", (ROOT / "generated" / "c" / "mrm_aci_f32.c").read_bytes()), ("kernels", kernels_c)):
        (work / f"lib_{math}.c").write_bytes(src)
        exes[math] = work / f"bench_f32_{math}"
        subprocess.run(["gcc", *CFLAGS, f"-I{work}", str(work / "bench_f32.c"), str(work / f"lib_{math}.c"),
                        str(work / "casadi_step_f32.c"), "-o", str(exes[math]), "-lm"], check=True)
    rows = {"generated C float32, mrm_f32_step_eval": (exes["libm"], "e", "mrm_f32_step_eval"),
            "generated C float32 `--math kernels`, mrm_f32_step_eval": (exes["kernels"], "e", "mrm_f32_step_eval"),
            "CasADi CodeGenerator, casadi_real = float": (exes["libm"], "c", "casadi_step_f32"),
            "floor: the step's expf/tanf/atanf calls only": (exes["libm"], "x", "floor_f32")}
    return {label: {"ir": _ir(exe, mode, fn), "ns": _ns(exe, mode, n_calls)} for label, (exe, mode, fn) in rows.items()}


def m4f_counts(spec, step, kernels_dir: Path, work: Path, steps: int = 100) -> dict[str, dict]:
    """newlib / kernels → the exact instruction count per ``aci_step`` on QEMU over the first ``steps``
    recorded closed-loop samples (min/mean/max), and for the kernels the tally by function."""
    from mrm_codegen.backends import cross, resources
    from mrm_codegen.backends.c import targets
    from mrm_codegen.simulate.record import record_controller_inputs

    t = targets.TARGETS["cortex-m4f"]
    rec = record_controller_inputs(spec, steps)
    sizes = {name: step.port(name).size for name in ("state", "u", "diag")}
    out = {}
    for name, cdir in (("newlib", ROOT / "generated" / "c"), ("kernels", kernels_dir)):
        elf = cross.build_firmware(t, cdir, "mrm_aci_f32", "mrm_f32_", work / f"fw-{name}", "float")
        hist: dict[int, int] = {}
        out[name] = resources.count_step_instructions(t, elf, rec.meas, rec.ref, "mrm_f32_fw_mark", sizes, "float",
                                                      hist)
        out[name]["by_function"] = {k: v / steps for k, v in resources.instructions_by_function(elf, hist).items()}
        out[name]["toolchain"] = resources.qemu_version(t)
    return out


def kernels_section(res: dict, f32: dict[str, dict], m4f: dict[str, dict], calls: dict[str, int]) -> list[str]:
    """The report's issue-15 section: the float32 and M4F tables and both goals, with what remains."""
    ours, kern, cas, floor = res["e"], res["k"], res["c"], res["x"]
    (l32, k32, c32, x32) = f32.values()
    L = ["## `--math kernels` (issue 15)", "",
         "Float32 on the host (same inputs rounded to float, -O2):", "",
         "| variant | ns/step | instructions/step |", "|---|---:|---:|"]
    L += [f"| {label} | {r['ns']:.1f} | {r['ir']:,.0f} |" for label, r in f32.items()]
    nl, kn = m4f["newlib"], m4f["kernels"]
    L += ["", f"Float32 on the Cortex-M4F (`mrm_f32_aci_step`, the flat API as a firmware calls it; exact "
          f"instruction count on {nl['toolchain']}, first {nl['steps']} recorded closed-loop samples):", "",
          "| variant | instructions/step (min / mean / max) | M4 cycle model, max |", "|---|---:|---:|",
          f"| newlib expf/tanf/fminf/fmaxf | {nl['instructions_min']:,} / {nl['instructions_mean']:,.0f} / "
          f"{nl['instructions_max']:,} | {nl['m4_cycles_max']:,} |",
          f"| `--math kernels` | {kn['instructions_min']:,} / {kn['instructions_mean']:,.0f} / "
          f"{kn['instructions_max']:,} | {kn['m4_cycles_max']:,} |", ""]
    goal_h, goal_m = 0.65 * cas["ir"], 0.6 * nl["instructions_mean"]
    met_h, met_m = kern["ir"] <= goal_h, kn["instructions_mean"] <= goal_m
    top = ", ".join(f"`{k}` {v:,.0f}" for k, v in list(kn["by_function"].items())[:7])
    flat = sum(v for k, v in kn["by_function"].items() if k not in ("mrm_f32_step_eval", "atanf")
               and not k.startswith("mrm_f32_kernel"))
    L += [f"- **Host double step <= 0.65x CasADi's instructions: {'met' if met_h else 'NOT met'}** "
          f"({kern['ir']:,.0f} vs {cas['ir']:,.0f}, {kern['ir'] / cas['ir']:.2f}x; the goal is {goal_h:,.0f}"
          + ("" if met_h else f", missed by {kern['ir'] - goal_h:,.0f} instructions") + "). "
          f"The libm step is {ours['ir']:,.0f}: the kernels save {ours['ir'] - kern['ir']:,.0f} "
          f"({1 - kern['ir'] / ours['ir']:.0%}); the floor of the libm calls is {floor['ir']:,.0f}. "
          f"Float32 on the host: {k32['ir']:,.0f} vs {l32['ir']:,.0f} (libm) and {c32['ir']:,.0f} (CasADi with "
          f"float, which calls the double libm: {k32['ir'] / c32['ir']:.2f}x); its floor {x32['ir']:,.0f}.",
          f"- **M4F float32 step <= 0.6x the newlib step: {'met' if met_m else 'NOT met'}** "
          f"({kn['instructions_mean']:,.0f} vs {nl['instructions_mean']:,.0f}, "
          f"{kn['instructions_mean'] / nl['instructions_mean']:.2f}x; the goal is {goal_m:,.0f}"
          + ("" if met_m else f", missed by {kn['instructions_mean'] - goal_m:,.0f}") + "). "
          f"Where the kernel step's instructions go: {top}. The flat API's own work (input/output finiteness, "
          f"parameter checks, the state copy) is {flat:,.0f} of them, the same with newlib; the computation "
          f"alone (`mrm_f32_step_eval` with its kernels and atanf) is "
          f"{kn['instructions_mean'] - flat:,.0f} vs {nl['instructions_mean'] - flat:,.0f} with newlib "
          f"({(kn['instructions_mean'] - flat) / (nl['instructions_mean'] - flat):.2f}x).",
          f"- What the kernels are: exp (about 37 instructions a call on the host fast path against 64 for "
          f"glibc, 30 against 67 for newlib's expf on the M4F), tan (Taylor sin/cos, about 60 against 88 for "
          f"glibc) and fmin/fmax (a comparison against a libm call); {calls.get('atan', 0)} atan of parameters "
          "stay libm's (parameter-only work for a `prepare` step). Shared exponentials were measured and NOT "
          "kept: the critic Gaussians as products of 4 exponentials per joint (40 -> 30 exp calls) took the "
          "double kernel step about 300 instructions lower but widened 131 of the manifest's 388 budgets, up "
          "to 10x (docs/accuracy.md, \"Shared exponentials\").",
          "- What remains of the host step: the law's arithmetic (per joint 9 identifier and 9 critic Gaussians "
          "with their derivatives, RISE, (42) with the projection, (57) with its normalisation, both actors, "
          "the filters), the loads of 227 inputs and 98 stores, about 30 reciprocals of parameters and the "
          "2 atan (the last two a `prepare` step's).",
          "- **Proposal (not done): make `--math kernels` the default.** Every budget of its manifest is at most "
          "the libm one (tests/backends/test_math_kernels_library.py), every kernel's error bound is proven, and it is "
          "faster on every target measured here (host double and float32, the M4F). What the switch would "
          "change: `generated/` and its manifest (regenerated); the Frama-C Eva analysis and the fuzz campaign "
          "to re-run on the kernels' C (type punning through unions, the libm path beyond fl(pi/2)); the "
          "float32 library's flash on the M4F (about 22 kB against 16 kB with newlib, the kernels being inlined "
          "at each call; the 24 kB goal still holds, docs/embedded.md); and tan's measured error (3.1 u against "
          "glibc's < 1 ulp, within the 8 u the budgets allowed libm).", ""]
    return L
