"""The float32 `--math kernels` library on the Cortex-M4F (issue 15, item 3): the test firmware runs it on
QEMU over the recorded closed-loop inputs, single precision only, within its manifest's budgets, and it
executes fewer instructions per step than the same library with newlib's expf/tanf/fminf/fmaxf.

Tolerances as in tests/backends/test_firmware_qemu.py, from the budgets of the `--math kernels` manifest (b_s) and
the double library's (b_d): replay |M4F - double| <= b_s + b_d, |M4F - host kernels float32| <= 2 b_s;
free-running u within b_s of both.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from firmware_cases import CDIR, M4F, ROOT, manifest_budget, require, violations

from mrm_codegen.backends import cross, resources, toolchain
from mrm_codegen.backends.c.firmware import ideal_tracking_inputs
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.symbolic.parameters import param_values
from mrm_codegen.validation import load_valid_spec

pytestmark = [pytest.mark.slow, pytest.mark.compile, pytest.mark.cross]

STEPS = 1000
LIB, PREFIX = "mrm_aci_f32", "mrm_f32_"


@pytest.fixture(scope="module")
def case(tmp_path_factory, kernels_build, shipped_recording):
    require("arm-none-eabi-gcc", "qemu-system-arm")
    spec = load_valid_spec(None)
    step, init, _ = build_functions(spec)
    # the session's --math kernels build of both precisions (tests/conftest.py): its float32 C and its single
    # budgets are those of a single-precision build (the same bytes, the same 194 budgets)
    files = kernels_build
    kdir = tmp_path_factory.mktemp("kernels-c")
    for suffix in (".c", ".h"):
        (kdir / f"{LIB}{suffix}").write_bytes(files[f"c/{LIB}{suffix}"])
    sizes = {name: step.port(name).size for name in ("state", "u", "diag")}
    elfs = {math: cross.build_firmware(M4F, cdir, LIB, PREFIX, tmp_path_factory.mktemp(f"fw-{math}"))
            for math, cdir in (("kernels", kdir), ("libm", CDIR))}
    rec = shipped_recording  # record_controller_inputs(spec, STEPS), tests/conftest.py
    assert rec.meas.shape[0] == STEPS
    run = cross.run_firmware(M4F, elfs["kernels"], sizes, rec.meas, rec.ref, rec.state)
    ksrc = {f"{LIB}{s}": (kdir / f"{LIB}{s}").read_text() for s in (".c", ".h")}
    dsrc = {f"mrm_aci{s}": (CDIR / f"mrm_aci{s}").read_text() for s in (".c", ".h")}
    libs = {"single": toolchain.GeneratedC(toolchain.compile_shared(ksrc, "fwk_f32"), [init, step], "single", PREFIX),
            "double": toolchain.GeneratedC(toolchain.compile_shared(dsrc, "fwk_f64"), [init, step], "double", "mrm_")}
    return {"spec": spec, "step": step, "rec": rec, "run": run, "elfs": elfs, "libs": libs, "sizes": sizes,
            "params": np.array(param_values(spec)), "manifest": json.loads(files["manifest.json"]),
            "double_manifest": json.loads((ROOT / "generated" / "manifest.json").read_text())}


def _free_run(lib, rec, p):
    s = lib("init", rec.meas[0].astype(lib.dtype), rec.ref[0].astype(lib.dtype), p)[0]
    us = []
    for k in range(rec.meas.shape[0]):
        u, s, _ = lib("step", s, rec.meas[k].astype(lib.dtype), rec.ref[k].astype(lib.dtype), p)
        us.append(u)
    return np.array(us)


def test_kernels_on_the_m4f_within_the_budgets(case):
    rec, run, libs, p = case["rec"], case["run"], case["libs"], case["params"]
    assert not np.any(run.status), f"status {sorted(set(run.status.tolist()))}"
    ports = ("u", "state_next", "diag")
    bs = {port: manifest_budget(case["manifest"], "step", port, "single") for port in ports}
    bd = {port: manifest_budget(case["double_manifest"], "step", port, "double") for port in ports}
    k = np.broadcast_to(p, (STEPS, p.size))
    host32 = libs["single"]("step", rec.state.astype(np.float32), rec.meas.astype(np.float32),
                            rec.ref.astype(np.float32), k)
    host64 = libs["double"]("step", rec.state, rec.meas, rec.ref, k)
    bad: list[str] = []
    for port, got, h32, h64 in zip(("u", "state_next", "diag"), (run.u_replay, run.state_next, run.diag), host32,
                                   host64, strict=True):
        bad += violations(got, h32, 2 * bs[port], f"replay {port} vs host kernels float32")
        bad += violations(got, h64, bs[port] + bd[port], f"replay {port} vs double")
    bad += violations(run.u, _free_run(libs["single"], rec, p), bs["u"], "free-running u vs host float32")
    bad += violations(run.u, _free_run(libs["double"], rec, p), bs["u"], "free-running u vs double")
    assert not bad, "\n".join(bad)


def test_the_linked_kernel_firmware_has_no_double_and_no_libm_exp(case):
    elf = case["elfs"]["kernels"]
    assert cross.hidden_double(elf) == {}
    defined = cross.defined_symbols(elf)
    assert not {"expf", "fminf", "fmaxf"} & defined.keys()
    assert "tanf" in defined  # the tan kernel's path beyond fl(pi/2), unreachable within the contract
    assert not [s for s in defined if s.startswith("__aeabi_d") or s.endswith("df3")]


def test_kernels_take_fewer_instructions_than_newlib(case):
    """Counted exactly on QEMU over 3 ideal-tracking steps; the per-function tally adds up to the count."""
    spec, step = case["spec"], case["step"]
    meas, ref = ideal_tracking_inputs(step, spec.reference.amplitude, spec.reference.offset, spec.reference.period,
                                      spec.model.gear, spec.controller.sample_period, 3)
    counts, tallies = {}, {}
    for math, elf in case["elfs"].items():
        hist: dict[int, int] = {}
        counts[math] = resources.count_step_instructions(M4F, elf, meas, ref, f"{PREFIX}fw_mark", case["sizes"],
                                                         histogram=hist)
        tallies[math] = resources.instructions_by_function(elf, hist)
        assert sum(tallies[math].values()) == 3 * counts[math]["instructions_mean"]
    assert counts["kernels"]["instructions_max"] < 0.8 * counts["libm"]["instructions_min"], counts
    assert "expf" in tallies["libm"] and "expf" not in tallies["kernels"]
