"""The compiled closed loop computes the same bits whatever libm variant the CPU selects (issue 20).

glibc picks its exp, sin, cos, tan, atan and tanh at load time by CPU (FMA/AVX2 or SSE2 code, ifunc), and the
variants differ in the last bit for some arguments; the loop is chaotic at the encoder-count level, so one bit
anywhere changes the trajectory. The simulation therefore calls only its deterministic kernels
(docs/simulation.md, "Deterministic math"). Checked here: (1) no build the harness makes (the normal loop with the
proposed controller in double and float32 and with the baseline, the fault loop in both precisions) imports a
transcendental from libm; (2) a seeded 3-s run with a collision (at t = 2 s) and quantised sensors, with the
double and with the float32 library, in two subprocesses each, one on glibc's non-FMA code path
(``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX``) and NumPy's baseline SIMD
(``NPY_DISABLE_CPU_FEATURES=X86_V3``), gives bit-identical logs. The same probe run on libm itself shows that the
two environments do select different libm code (otherwise the comparison proves nothing and is skipped).
(3) The same run built by gcc and by clang gives the same bits too.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest
from test_sim_kernels import TRANSCENDENTAL
from tests_paths import SPECS

from mrm_codegen.backends.c.harness import SIM_FLAGS
from mrm_codegen.simulate.c_loop import compiled_loop, library_defaults
from mrm_codegen.simulate.fault_loop import compiled_fault_loop
from mrm_codegen.simulate.scenario import make_scenario
from mrm_codegen.validation import load_valid_spec

pytestmark = [pytest.mark.compile]

VARIANT = {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX", "NPY_DISABLE_CPU_FEATURES": "X86_V3"}

#: a seeded closed-loop run: the sha256 of every logged array (bytes) and the collision times
RUN = r"""
import hashlib, sys
import numpy as np
from mrm_codegen.simulate import run_closed_loop
log = run_closed_loop(sys.argv[1], method="proposed", duration=3.0, seed=3, quantised=True, precision=sys.argv[2])
h = hashlib.sha256()
for k in ("t", "u", "diag", "state", "q", "qd", "qdd", "tau_J", "d_c", "tau_ext", "q_d", "qd_d"):
    h.update(np.ascontiguousarray(getattr(log, k)).tobytes())
print(h.hexdigest(), [c[0] for c in log.collisions], float(np.abs(log.d_c).max()))
"""

#: libm's own functions on 10^5 arguments: differs between the environments iff they select different libm code
PROBE = r"""
import ctypes, ctypes.util, hashlib, random
libm = ctypes.CDLL(ctypes.util.find_library("m"))
rnd = random.Random(0)
x = [rnd.uniform(-10.0, 10.0) for _ in range(100000)]
h = hashlib.sha256()
for name in ("exp", "sin", "cos", "tan", "atan", "tanh"):
    f = getattr(libm, name)
    f.restype, f.argtypes = ctypes.c_double, [ctypes.c_double]
    h.update(repr([f(v) for v in x]).encode())
print(h.hexdigest())
"""


def _env(variant: bool, cc: str | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in VARIANT}
    if cc is not None:
        env["CC"] = cc
    return {**env, **VARIANT} if variant else env


def _run(code: str, *args: str, variant: bool, cc: str | None = None) -> str:
    r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, env=_env(variant, cc),
                       timeout=900)
    assert r.returncode == 0, r.stderr
    return r.stdout.strip()


def _imports(path: str) -> set[str]:
    out = subprocess.run(["nm", "-D", "--undefined-only", path], capture_output=True, text=True, check=True).stdout
    return {ln.split()[-1].split("@")[0] for ln in out.splitlines() if ln.strip()}


def test_simulation_builds_import_no_transcendental():
    spec = load_valid_spec(SPECS / "paper.toml")
    s = make_scenario(spec, "proposed", 1.0)
    b = make_scenario(spec, "baseline", 1.0, baseline_gains=(0.3, 0.3))
    libs = {"proposed double": compiled_loop(s.st, s.ps, "proposed", library_defaults(s), "double"),
            "proposed single": compiled_loop(s.st, s.ps, "proposed", library_defaults(s), "single"),
            "baseline double": compiled_loop(b.st, b.ps, "baseline", library_defaults(b), "double"),
            "fault double": compiled_fault_loop(s.st, s.ps, library_defaults(s), "double"),
            "fault single": compiled_fault_loop(s.st, s.ps, library_defaults(s), "single")}
    for what, f in libs.items():
        imported = _imports(f._lib._name)
        assert not imported & TRANSCENDENTAL, f"{what}: {sorted(imported & TRANSCENDENTAL)}"
        assert imported <= {"sqrt", "sqrtf", "floor", "fabs", "memcpy", "memset", "_ITM_deregisterTMCloneTable",
                            "_ITM_registerTMCloneTable", "__cxa_finalize", "__gmon_start__"}, f"{what}: {imported}"
    assert "-ffp-contract=off" in SIM_FLAGS


def test_trajectory_is_libm_variant_independent():
    if _run(PROBE, variant=False) == _run(PROBE, variant=True):
        pytest.skip("this CPU gives libm no second code path to compare (no FMA/AVX2)")
    spec = str(SPECS / "paper.toml")
    for precision in ("double", "single"):
        plain, variant = _run(RUN, spec, precision, variant=False), _run(RUN, spec, precision, variant=True)
        digest, collisions, peak = plain.split(" ", 1)[0], plain.split(" ", 1)[1], plain.rsplit(" ", 1)[1]
        assert collisions.startswith("[2.0]") and float(peak) > 0.1  # the run has its collision (mode A, >= 0.2 Nm)
        assert len(digest) == 64
        assert variant == plain, precision


def test_trajectory_is_compiler_independent():
    """The same run built by gcc and by clang (``$CC``, the loop's flags): the kernels' fixed operation order and
    -ffp-contract=off leave neither compiler a choice that changes a bit."""
    if not (shutil.which("gcc") and shutil.which("clang")):
        pytest.skip("needs gcc and clang")
    spec = str(SPECS / "paper.toml")
    assert _run(RUN, spec, "double", variant=False, cc="gcc") == _run(RUN, spec, "double", variant=False, cc="clang")
