"""The committed outputs are the same bits on every machine (docs/reproducibility.md).

``mrm-codegen generate`` and both ``mrm-codegen verify`` commands of the README run in subprocesses under
other machines' numerical libraries, emulated on this one:

* OpenBLAS kernels (``OPENBLAS_CORETYPE``: Prescott, Nehalem, Haswell, Zen, and SkylakeX where the CPU has
  AVX-512) and thread counts (``OPENBLAS_NUM_THREADS`` 1 and 2): another CPU's BLAS/LAPACK;
* NumPy's baseline SIMD instead of the best the CPU has (``NPY_DISABLE_CPU_FEATURES``): another CPU's NumPy
  ufunc loops (exp, tanh, … have AVX2 and AVX-512 variants);
* glibc's SSE2 libm instead of its FMA/AVX2 variants (``GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX``):
  a CPU without FMA.

Each output must be byte-identical to the committed ``generated/`` and ``verify/``. Each variant is one
subprocess per command (the libraries read these variables when they load); the variants run two at a time.
"""

from __future__ import annotations

import difflib
import filecmp
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from tests_paths import ROOT

pytestmark = [pytest.mark.cli]


def _cpu_flags() -> set[str]:
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return set()
    return {f for line in text.splitlines() if line.startswith("flags") for f in line.split(":", 1)[1].split()}


FLAGS = _cpu_flags()
#: what the Haswell/Zen kernels and the FMA/AVX2 dispatch need; without it those variants cannot be selected here
HAS_AVX2_FMA = {"avx2", "fma"} <= FLAGS


#: (name, environment) of each emulated machine; every core type once, both thread counts, and the NumPy and
#: glibc dispatch switched down in some
NUMPY_BASELINE = "X86_V3 X86_V4 AVX512_ICL AVX512_SPR"
GLIBC_SSE2 = "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX"
VARIANTS: list[tuple[str, dict[str, str]]] = [
    ("prescott-1-baseline-sse2", {"OPENBLAS_CORETYPE": "Prescott", "OPENBLAS_NUM_THREADS": "1",
                                  "NPY_DISABLE_CPU_FEATURES": NUMPY_BASELINE, "GLIBC_TUNABLES": GLIBC_SSE2}),
    ("nehalem-2", {"OPENBLAS_CORETYPE": "Nehalem", "OPENBLAS_NUM_THREADS": "2"}),
]
if HAS_AVX2_FMA:
    VARIANTS += [("haswell-1-baseline", {"OPENBLAS_CORETYPE": "Haswell", "OPENBLAS_NUM_THREADS": "1",
                                         "NPY_DISABLE_CPU_FEATURES": NUMPY_BASELINE}),
                 ("zen-2-sse2", {"OPENBLAS_CORETYPE": "Zen", "OPENBLAS_NUM_THREADS": "2",
                                 "GLIBC_TUNABLES": GLIBC_SSE2})]
if "avx512f" in FLAGS:
    VARIANTS.append(("skylakex-2", {"OPENBLAS_CORETYPE": "SkylakeX", "OPENBLAS_NUM_THREADS": "2"}))

#: the README's output commands, each with the committed folder it must reproduce
COMMANDS = [("generate", ["generate"], "generated"),
            ("verify", ["verify", "--quiet"], "verify"),
            ("verify-paper", ["verify", "--spec", "specs/paper.toml", "--quiet"], "verify/paper")]


def _run(variant: str, env_extra: dict[str, str], out: Path) -> list[str]:
    """Run every command under ``env_extra``; the differences from the committed outputs, one line each."""
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS", "NPY_DISABLE_CPU_FEATURES", "GLIBC_TUNABLES",
                        "OMP_NUM_THREADS")}
    env.update(env_extra)
    problems = []
    for name, args, committed in COMMANDS:
        dest = out / variant / name
        # from the repository root, as the README's commands run: verify records ./generated/manifest.json
        proc = subprocess.run([sys.executable, "-m", "mrm_codegen", *args, "--out", str(dest)], cwd=ROOT, env=env,
                              capture_output=True, text=True, timeout=900)
        if proc.returncode not in (0, 1):  # verify exits 1 for the shipped specs (a required condition fails)
            problems.append(f"{variant}: {name} exited {proc.returncode}: {proc.stderr.strip()[-400:]}")
            continue
        problems += [f"{variant}: {name}: {p}" for p in _differences(ROOT / committed, dest)]
    return problems


def _differences(want: Path, got: Path) -> list[str]:
    """Files that differ between the committed folder and the fresh output (nested report folders excluded)."""
    out = []
    cmp = filecmp.dircmp(want, got)
    stack = [(cmp, "")]
    while stack:
        c, rel = stack.pop()
        out += [f"only committed: {rel}{f}" for f in c.left_only if not (want / rel / f).is_dir()]
        out += [f"only new: {rel}{f}" for f in c.right_only]
        for f in c.common_files:
            a, b = want / rel / f, got / rel / f
            if a.read_bytes() != b.read_bytes():
                out.append(f"{rel}{f} differs" + _first_difference(a, b))
        for sub, sc in c.subdirs.items():
            if (got / rel / sub).exists() and not (rel == "" and sub == "paper"):
                stack.append((sc, f"{rel}{sub}/"))
    return out


def _first_difference(a: Path, b: Path) -> str:
    try:
        la, lb = a.read_text().splitlines(), b.read_text().splitlines()
    except UnicodeDecodeError:
        return " (binary)"
    diff = [d for d in difflib.unified_diff(la, lb, lineterm="", n=0) if d[:1] in "+-" and d[:3] not in ("+++", "---")]
    return ": " + " | ".join(x.strip()[:160] for x in diff[:4])


@pytest.mark.slow
def test_generate_and_verify_are_byte_identical_under_other_machines_libraries(tmp_path):
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda v: _run(v[0], v[1], tmp_path), VARIANTS))
    problems = [p for r in results for p in r]
    assert not problems, "\n".join(problems)


@pytest.mark.skipif(not HAS_AVX2_FMA, reason="this CPU has no AVX2/FMA code paths to switch off")
def test_the_emulation_changes_what_the_libraries_compute():
    """The premise: each switch really selects other code on this machine, so the test above compares other
    machines' arithmetic (a NumPy least-squares fit and exp sum, and libm's exp, differ in their last bits)."""
    probe = ("import hashlib, math, numpy as np; x = np.linspace(-3, 3, 100001); "
             "A = np.vander(np.linspace(-1, 1, 401), 9); b = np.sin(np.linspace(0, 3, 401)); "
             "w = np.linalg.lstsq(A, b, rcond=None)[0]; h = lambda a: hashlib.sha256(a.tobytes()).hexdigest(); "
             "print(h(w), h(np.tanh(x)), h(np.array([math.exp(v) for v in x])))")

    def run(extra: dict[str, str]) -> list[str]:
        env = {**os.environ, **extra}
        return subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True,
                              check=True).stdout.split()

    base = run({"OPENBLAS_CORETYPE": "Haswell"})
    assert run({"OPENBLAS_CORETYPE": "Prescott"})[0] != base[0]
    assert run({"OPENBLAS_CORETYPE": "Haswell", "NPY_DISABLE_CPU_FEATURES": NUMPY_BASELINE})[1] != base[1]
    assert run({"OPENBLAS_CORETYPE": "Haswell", "GLIBC_TUNABLES": GLIBC_SSE2})[2] != base[2]
