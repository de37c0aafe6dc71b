"""The float32 controller on the target ISA (issue 11, item 3): the test firmware (startup with the FPU
enabled, linker script, semihosting main; mrm_codegen/backends/c/firmware.py) runs the float32 init and
1,000 steps on QEMU's mps2-an386 (Cortex-M4) over the controller inputs recorded from the reference
closed loop, and its outputs are compared with the host float32 library and the double library.

Tolerances, per output signal, from the manifest's error budgets (docs/accuracy.md): b_s (single) and b_d
(double) bound or estimate |library - exact| for ONE step from the same inputs. So

- replay (each step from the double run's state, rounded to float): |M4F - double| <= b_s + b_d and
  |M4F - host float32| <= 2 b_s (both float libraries within b_s of the exact value; they differ only in
  libm, newlib against glibc, and the budget already allows 4 ulp per libm call);
- free running (the firmware's own state, as in a product): |u_M4F - u_host float32| and
  |u_M4F - u_double| <= b_s(u). A float state drifts from the double one over the steps, which one
  step's budget does not bound; that the drift stays below it over this sequence is what is checked,
  and a divergence (or an FPU, ABI or libm fault) exceeds it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from firmware_cases import CDIR, M4F, ROOT, manifest_budget, require, violations

from mrm_codegen.backends import cross, toolchain
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.symbolic.parameters import param_values
from mrm_codegen.validation import load_valid_spec

pytestmark = [pytest.mark.cross]

STEPS = 1000
MANIFEST = json.loads((ROOT / "generated" / "manifest.json").read_text())


def budget(fn: str, port: str, precision: str) -> np.ndarray:
    return manifest_budget(MANIFEST, fn, port, precision)


@pytest.fixture(scope="module")
def case(tmp_path_factory, shipped_recording):
    require("arm-none-eabi-gcc", "qemu-system-arm")
    spec = load_valid_spec(None)
    step, init, _ = build_functions(spec)
    rec = shipped_recording  # record_controller_inputs(spec, STEPS), tests/conftest.py
    elf = cross.build_firmware(M4F, CDIR, "mrm_aci_f32", "mrm_f32_", tmp_path_factory.mktemp("fw"))
    sizes = {name: step.port(name).size for name in ("state", "u", "diag")}
    run = cross.run_firmware(M4F, elf, sizes, rec.meas, rec.ref, rec.state)
    libs = {}
    for prec, base, prefix in (("single", "mrm_aci_f32", "mrm_f32_"), ("double", "mrm_aci", "mrm_")):
        sources = {f"{base}{s}": (CDIR / f"{base}{s}").read_text() for s in (".c", ".h")}
        libs[prec] = toolchain.GeneratedC(toolchain.compile_shared(sources, f"fw_{base}"), [init, step], prec, prefix)
    return {"rec": rec, "run": run, "elf": elf, "libs": libs, "params": np.array(param_values(spec))}


def _free_run(lib, rec, p):
    dtype = lib.dtype
    s = lib("init", rec.meas[0].astype(dtype), rec.ref[0].astype(dtype), p)[0]
    us = []
    for k in range(rec.meas.shape[0]):
        u, s, _ = lib("step", s, rec.meas[k].astype(dtype), rec.ref[k].astype(dtype), p)
        us.append(u)
    return np.array(us)


def test_the_recording_is_what_the_double_controller_saw(case):
    """The recorded inputs reproduce the closed loop's commands through the double library (the NumPy
    controller of the loop and the C library agree to the double budget, 2 b_d)."""
    rec, p = case["rec"], case["params"]
    u, _, _ = case["libs"]["double"]("step", rec.state, rec.meas, rec.ref, np.broadcast_to(p, (STEPS, p.size)))
    assert not violations(u, rec.u, 2 * budget("step", "u", "double"), "u")
    assert rec.meas.shape[0] == STEPS >= 1000


def test_float32_on_the_m4f_matches_the_host_and_double_libraries(case):
    rec, run, libs, p = case["rec"], case["run"], case["libs"], case["params"]
    assert not np.any(run.status), f"status {sorted(set(run.status.tolist()))}"  # MRM_F32_OK every step
    bs = {port: budget("step", port, "single") for port in ("u", "state_next", "diag")}
    bd = {port: budget("step", port, "double") for port in ("u", "state_next", "diag")}
    bad = violations(run.state0, libs["single"]("init", rec.meas[0].astype(np.float32),
                                                  rec.ref[0].astype(np.float32), p)[0],
                     2 * budget("init", "state0", "single"), "state0 vs host float32")
    k = np.broadcast_to(p, (STEPS, p.size))
    host32 = libs["single"]("step", rec.state.astype(np.float32), rec.meas.astype(np.float32),
                            rec.ref.astype(np.float32), k)
    host64 = libs["double"]("step", rec.state, rec.meas, rec.ref, k)
    m4f = (run.u_replay, run.state_next, run.diag)
    for port, got, h32, h64 in zip(("u", "state_next", "diag"), m4f, host32, host64, strict=True):
        bad += violations(got, h32, 2 * bs[port], f"replay {port} vs host float32")
        bad += violations(got, h64, bs[port] + bd[port], f"replay {port} vs double")
    bad += violations(run.u, _free_run(libs["single"], rec, p), bs["u"], "free-running u vs host float32")
    bad += violations(run.u, _free_run(libs["double"], rec, p), bs["u"], "free-running u vs double")
    assert not bad, "\n".join(bad)


def test_a_divergence_fails_the_comparison(case):
    """The comparison can fail: one step's command off by twice its budget is reported."""
    run = case["run"]
    u = run.u.astype(np.float64).copy()
    tol = budget("step", "u", "single")
    assert not violations(u, run.u, tol, "u")
    u[STEPS // 2, 1] += 2 * tol[1]
    assert violations(u, run.u, tol, "u") == [f"u[1]: |diff| {2 * tol[1]:.3g} > {tol[1]:.3g}"]
    u[0, 0] = np.nan
    assert len(violations(u, run.u, tol, "u")) == 2


def test_the_linked_firmware_has_no_double(case):
    """The whole program QEMU ran (library, main, startup and newlib's libm) has no soft-double helper
    and no double instruction: what the M4F executes is single precision only."""
    assert cross.hidden_double(case["elf"]) == {}
    defined = cross.defined_symbols(case["elf"])
    assert "expf" in defined and not [s for s in defined if s.startswith("__aeabi_d") or s.endswith("df3")]


def test_the_stack_the_run_reached_is_within_the_call_graph_bound(case):
    """The startup paints the free RAM; the depth the 1,000 steps reached (startup, main, library, libm)
    is at most the call-graph bound from the reset handler (tan argument clamped as the code does)."""
    from mrm_codegen.backends import stack

    elf = case["elf"]
    calls, frames, _ = stack.call_graph(elf)
    su = stack.stack_usage(sorted(elf.parent.glob("*.su")))
    clamped = {f: set() if f == "__kernel_rem_pio2f" else calls[f] - {"__kernel_rem_pio2f"} for f in calls}
    bound, _ = stack.worst_stack("Reset_Handler", clamped, frames, su)
    assert 512 < case["run"].stack_used <= bound, (case["run"].stack_used, bound)
