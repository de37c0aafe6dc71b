"""``generate --math kernels``: the library calls the generated exp and tan kernels, builds warning-free
with gcc and clang in both precisions, carries the kernel's bound in its manifest, and agrees with the libm library
(the committed ``generated/``) within the two libraries' budgets: each is within its own budget of the
exact value, so their difference is within the sum."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from mrm_codegen.backends import exp_bound, tan_bound
from mrm_codegen.backends.toolchain import GeneratedC, compile_shared
from mrm_codegen.generate import BUDGET_SAMPLES, BUDGET_SEED, build_files
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.pipeline.inputs import n_draws, sample_inputs
from mrm_codegen.spec import load_spec, shipped_spec_path
from mrm_codegen.symbolic.parameters import param_values

ROOT = Path(__file__).resolve().parents[1]
GEN = ROOT / "generated"
STRICT = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
LIBS = {"double": ("mrm_aci", "mrm_"), "single": ("mrm_aci_f32", "mrm_f32_")}


@pytest.fixture(scope="module")
def kernels():
    spec = load_spec(None)
    files = build_files(spec, shipped_spec_path(), "both", shipped=True, math="kernels")
    return spec, {k: v.decode() for k, v in files.items()}


def _code(text: str) -> str:
    return re.sub(r"/\*.*?\*/", " ", text, flags=re.S)


def _budget(e: dict, prec: str) -> float:
    return e.get(f"{prec}_bound", e.get(f"{prec}_sampled"))


def test_exp_calls_are_the_kernel(kernels):
    _, files = kernels
    for base, prefix in LIBS.values():
        code = _code(files[f"c/{base}.c"])
        assert not re.search(r"(?<![\w])expf?\s*\(", code), f"{base}.c still calls libm exp"
        assert code.count(f"{prefix}kernel_exp(") > 40
        # libm's tan only in the kernel's path beyond fl(pi/2) (one call), the step's tan are the kernel's
        assert len(re.findall(r"(?<![\w])tanf?\s*\(", code)) == 1, f"{base}.c calls libm tan"
        assert code.count(f"{prefix}kernel_tan(") >= 3
        assert files[f"c/{base}.h"] == (GEN / "c" / f"{base}.h").read_text()  # the interface is unchanged
    manifest = json.loads(files["manifest.json"])
    assert manifest["c"]["math"]["exp"]["relative_error_bound_u"] == {p: exp_bound.bound_u(p) for p in LIBS}
    assert manifest["c"]["math"]["tan"]["relative_error_bound_u"] == {p: tan_bound.bound_u(p) for p in LIBS}


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_kernel_library_builds_strict(kernels, cc, tmp_path):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} not installed")
    _, files = kernels
    for prec, (base, _) in LIBS.items():
        extra = ["-Wdouble-promotion", "-Wconversion"] if prec == "single" else []
        src = {f"{base}.c": files[f"c/{base}.c"], f"{base}.h": files[f"c/{base}.h"]}
        compile_shared(src, f"{base}_k_{cc}", cc=cc, flags=STRICT + extra, cache_dir=tmp_path)


def test_kernels_agree_with_libm_within_the_budgets(kernels, tmp_path):
    spec, files = kernels
    step, init, comps = build_functions(spec)
    fns = {f.name: f for f in (init, step, *comps)}
    libm_manifest = json.loads((GEN / "manifest.json").read_text())
    k_manifest = json.loads(files["manifest.json"])
    k_entries = {e["name"]: e for e in k_manifest["functions"]}
    params = param_values(spec)
    for prec, (base, prefix) in LIBS.items():
        libs = {}
        for name, text in (("libm", (GEN / "c" / f"{base}.c").read_text()), ("kernels", files[f"c/{base}.c"])):
            so = compile_shared({f"{base}.c": text, f"{base}.h": files[f"c/{base}.h"]}, f"{base}_{name}",
                                flags=STRICT, cache_dir=tmp_path)
            libs[name] = GeneratedC(so, list(fns.values()), prec, prefix)
        rng = np.random.default_rng(BUDGET_SEED)
        worst = 0.0
        for entry in libm_manifest["functions"]:
            fn = fns[entry["name"]]
            x = sample_inputs(fn, spec, rng.random((BUDGET_SAMPLES, n_draws(fn))), params)
            a, b = libs["libm"](fn.name, *x), libs["kernels"](fn.name, *x)
            for k, port in enumerate(entry["outputs"]):
                allowed = np.array([_budget(s["error_budget"], prec) + _budget(t["error_budget"], prec) for s, t in
                                    zip(port["signals"], k_entries[fn.name]["outputs"][k]["signals"], strict=True)])
                err = np.max(np.abs(a[k].astype(np.float64) - b[k].astype(np.float64)), axis=0)
                assert np.all(err <= allowed), (prec, fn.name, port["name"], err[err > allowed])
                worst = max(worst, float(np.max(err / np.where(allowed > 0, allowed, np.inf))))
        assert 0.0 < worst  # the two libraries differ (the kernel is in use) and the check can see it


def test_float_kernel_library_for_the_m4f_has_no_hidden_double(kernels, tmp_path):
    """The float kernel computes in float only: compiled for the Cortex-M4F, the `--math kernels` library
    has the same double findings as the libm one (the CasADi boundary's conversions) and calls no expf
    (tanf only in the tan kernel's path beyond fl(pi/2))."""
    for tool in ("arm-none-eabi-gcc", "arm-none-eabi-nm", "arm-none-eabi-objdump"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} not installed")
    from firmware_cases import M4F

    from mrm_codegen.backends import cross
    _, files = kernels
    for name in ("mrm_aci_f32.c", "mrm_aci_f32.h"):
        (tmp_path / name).write_text(files[f"c/{name}"])
    obj = cross.compile_object(M4F, tmp_path / "mrm_aci_f32.c", tmp_path / "mrm_aci_f32.o",
                               ["-Werror", "-Wdouble-promotion"])
    found = cross.hidden_double(obj)
    casadi_entries = {f["c_symbol"]["single"] for f in json.loads(files["manifest.json"])["functions"]}
    assert set(found) <= casadi_entries, found
    assert "expf" not in cross.undefined_symbols(obj)
    assert {"tanf", "atanf"} <= set(cross.undefined_symbols(obj))
