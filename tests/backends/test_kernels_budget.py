"""The `--math kernels` manifest's bounds hold over the input contract: the hunt of
tests/backends/test_float32_budget.py run on the kernels library against the kernels manifest's own (smaller)
bounds. The torque estimate (13) is where both kernels act at once: exp(-c_W |tau|) and the tan of the
clamped torsion, up to its edge at the largest angles."""

from __future__ import annotations

import json

import numpy as np
import pytest
import test_float32_budget as fb

from mrm_codegen.backends.toolchain import GeneratedC, compile_shared

pytestmark = [pytest.mark.compile]


@pytest.fixture(scope="module")
def kctx(kernels_build):
    files = kernels_build  # generate --math kernels of the shipped spec (tests/conftest.py)
    libs = {}
    for prec, (base, prefix) in fb.LIBS.items():
        src = {f"{base}{ext}": files[f"c/{base}{ext}"].decode() for ext in (".c", ".h")}
        libs[prec] = GeneratedC(compile_shared(src, f"{base}_kernels", flags=["-std=c99", "-O2"]),
                                list(fb.FNS.values()), prec, prefix)
    manifest = json.loads(files["manifest.json"])
    budgets = {(f["name"], k, j): s["error_budget"] for f in manifest["functions"]
               for k, port in enumerate(f["outputs"]) for j, s in enumerate(port["signals"])}
    base = {name: [a[0] for a in fb.sample_inputs(fn, fb.SPEC, np.full((1, fb.n_draws(fn)), 0.5), fb.PARAMS)]
            for name, fn in fb.FNS.items()}
    return {"libs": libs, "budgets": budgets, "base": base}


def test_the_kernel_bounds_are_tighter(kctx):
    libm = json.loads((fb.GEN / "manifest.json").read_text())
    te = next(f for f in libm["functions"] if f["name"] == "torque_estimate")["outputs"][0]["signals"][0]
    k = kctx["budgets"][("torque_estimate", 0, 0)]
    for prec in fb.LIBS:
        assert k[f"{prec}_bound"] <= te["error_budget"][f"{prec}_bound"]


@pytest.mark.parametrize("prec", ["single", "double"])
def test_kernels_torque_estimate_worst_case_within_budget(kctx, prec):
    fb.test_torque_estimate_worst_case_within_budget(kctx, prec)
