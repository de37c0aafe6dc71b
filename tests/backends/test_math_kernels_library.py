"""``generate --math kernels``: the library calls the generated exp and tan kernels, builds warning-free
with gcc and clang in both precisions, carries the kernel's bound in its manifest, and agrees with the libm library
(the committed ``generated/``) within the two libraries' budgets: each is within its own budget of the
exact value, so their difference is within the sum."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from tests_paths import ROOT

from mrm_codegen.backends import exp_bound, tan_bound
from mrm_codegen.backends.toolchain import GeneratedC, compile_shared
from mrm_codegen.pipeline.budgets import BUDGET_SAMPLES, BUDGET_SEED
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.pipeline.inputs import n_draws, sample_inputs
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.parameters import param_values

pytestmark = [pytest.mark.compile, pytest.mark.cross]

GEN = ROOT / "generated"
STRICT = ["-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror"]
LIBS = {"double": ("mrm_aci", "mrm_"), "single": ("mrm_aci_f32", "mrm_f32_")}


@pytest.fixture(scope="module")
def kernels(kernels_build):
    spec = load_spec(None)
    files = kernels_build  # generate --math kernels of the shipped spec (tests/conftest.py)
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
        assert not re.search(r"(?<![\w])fm(in|ax)f?\s*\(", code), f"{base}.c calls libm fmin/fmax"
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
        # a cache of its own: this test checks the build (-Werror under this cc); the shared cache is keyed by the
        # compiler's name, not its version, so a library built by an earlier gcc would pass without a build
        compile_shared(src, f"{base}_k_{cc}", cc=cc, flags=STRICT + extra, cache_dir=tmp_path)


def test_kernels_agree_with_libm_within_the_budgets(kernels):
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
                                flags=STRICT)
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
    assert not {"expf", "fminf", "fmaxf"} & set(cross.undefined_symbols(obj))
    assert {"tanf", "atanf"} <= set(cross.undefined_symbols(obj))


@pytest.mark.parametrize("prec", ["double", "single"])
def test_fmin_fmax_kernels_follow_c99(prec):
    """The inline fmin/fmax: C99's NaN rule (a NaN loses to a number), bit-identical to libm's elsewhere
    (signed zeros aside, where C99 allows either)."""
    import ctypes

    from mrm_codegen.backends.c import math_kernels
    ct, dt = ("double", np.float64) if prec == "double" else ("float", np.float32)
    fs = "" if prec == "double" else "f"
    src = "\n".join(["#include <math.h>", *math_kernels.source(prec, "t_"),
                     f"void t_minmax(const {ct}* a, const {ct}* b, {ct}* y, long n)", "{",
                     "    for (long i = 0; i < n; ++i) {",
                     f"        y[4 * i] = t_kernel_fmin(a[i], b[i]); y[4 * i + 1] = fmin{fs}(a[i], b[i]);",
                     f"        y[4 * i + 2] = t_kernel_fmax(a[i], b[i]); y[4 * i + 3] = fmax{fs}(a[i], b[i]);",
                     "    }", "}", ""])
    lib = ctypes.CDLL(str(compile_shared({"mm.c": src}, f"mm_{prec}", flags=STRICT)))
    vals = np.array([np.nan, -np.inf, -1.5, -0.0, 0.0, 1e-40, 2.0, np.inf], dt)
    a, b = (np.ascontiguousarray(v) for v in np.meshgrid(vals, vals))
    a, b = a.ravel(), b.ravel()
    y = np.empty(4 * a.size, dt)
    ptr = np.ctypeslib.ndpointer(dt, flags="C_CONTIGUOUS")
    lib.t_minmax.argtypes = [ptr, ptr, ptr, ctypes.c_long]
    lib.t_minmax(a, b, y, a.size)
    y = y.reshape(-1, 4)
    zeros = (a == 0) & (b == 0)
    for k, libm in ((0, 1), (2, 3)):
        assert np.array_equal(y[~zeros, k], y[~zeros, libm], equal_nan=True), prec
        assert np.all(y[zeros, k] == 0)
    assert np.isnan(y[np.isnan(a) & np.isnan(b), 0]).all()


def test_docs_resource_section_measured_these_kernels(kernels):
    """docs/embedded.md's resource section names the sha256 prefix of the `--math kernels` float32 source it
    measured on the M4F; a change of the kernels makes it stale (run `python tools/firmware_report.py --write`)."""
    import hashlib

    text = (ROOT / "docs" / "embedded.md").read_text()
    section = text[text.index("<!-- BEGIN resources"):text.index("<!-- END resources -->")]
    digest = hashlib.sha256(kernels[1]["c/mrm_aci_f32.c"].encode()).hexdigest()[:16]
    assert f"`--math kernels` `mrm_aci_f32.c` {digest}" in section, "tools/firmware_report.py --write"


def test_kernel_budgets_are_never_wider_than_libm(kernels):
    """Every bound and estimate of the `--math kernels` manifest is at most the libm one (the committed
    generated/): the kernels' proven bounds (exp 2.2-2.3 u, tan 7.2-7.8 u) are below libm's 8 u allowance and
    fmin/fmax are exact, so switching never widens a budget."""
    libm = {f["name"]: f for f in json.loads((GEN / "manifest.json").read_text())["functions"]}
    k = {f["name"]: f for f in json.loads(kernels[1]["manifest.json"])["functions"]}
    n = 0
    for name, f in libm.items():
        for port, kport in zip(f["outputs"], k[name]["outputs"], strict=True):
            for sig, ksig in zip(port["signals"], kport["signals"], strict=True):
                for key, v in sig["error_budget"].items():
                    if not key.endswith("_measured"):
                        assert ksig["error_budget"][key] <= v, (name, sig["name"], key)
                        n += 1
    assert n > 300
