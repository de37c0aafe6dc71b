"""No hidden double (issue 11, item 2): the float32 library compiled for the Cortex-M4F calls no
soft-double helper or double libm function and has no double-precision VFP instruction in what a
firmware runs (the flat API and the ``_eval`` functions). Both detectors are shown to fire on a copy with
one ``double`` injected. The program linked from it for QEMU is checked whole in test_firmware_qemu.py."""

from __future__ import annotations

import json

import pytest
from firmware_cases import M4F, M7, ROOT, copy_library, require

from mrm_codegen.backends import cross

pytestmark = [pytest.mark.cross]

MANIFEST = json.loads((ROOT / "generated" / "manifest.json").read_text())
#: the CasADi entries mrm_f32_<f>: CasADi passes double, so they round their inputs to float and widen
#: the results (the only conversions by design; docs/embedded.md, CasADi entry points)
CASADI_ENTRIES = {f["c_symbol"]["single"] for f in MANIFEST["functions"]}


@pytest.fixture(scope="module")
def m4f_object(tmp_path_factory):
    require("arm-none-eabi-gcc", "arm-none-eabi-nm", "arm-none-eabi-objdump")
    d = copy_library(tmp_path_factory.mktemp("m4f"))
    return cross.compile_object(M4F, d / "mrm_aci_f32.c", d / "mrm_aci_f32.o", ["-Werror", "-Wdouble-promotion"])


def test_float32_object_for_the_m4f_has_no_double_outside_the_casadi_boundary(m4f_object):
    found = cross.hidden_double(m4f_object)
    assert set(found) <= CASADI_ENTRIES, {k: v for k, v in found.items() if k not in CASADI_ENTRIES}
    # at the boundary: conversions only, no arithmetic in double
    assert all(f in ("call __aeabi_f2d", "call __aeabi_d2f") for v in found.values() for f in v), found
    defined = cross.defined_symbols(m4f_object)
    for fn in MANIFEST["functions"]:  # the firmware's functions are there and clean
        name = fn["c_eval"]["single"]
        assert name in defined and name not in found
    for name in ("mrm_f32_aci_init", "mrm_f32_aci_step", "mrm_f32_default_params", "mrm_f32_check_params"):
        assert name in defined and name not in found


def test_the_detectors_read_the_object(m4f_object):
    """The checks see what they should: the float libm calls among the undefined symbols, single-precision
    VFP arithmetic in the disassembly (else an empty finding list would prove nothing)."""
    undefined = cross.undefined_symbols(m4f_object)
    assert {"expf", "tanf", "atanf"} <= set(undefined), undefined
    text = cross.disassembly(m4f_object)
    assert "vmul.f32" in text and "vadd.f32" in text and "vdiv.f32" in text


def _with_double(tmp_path):
    """A copy of the float library whose first expf call (in an _eval function) runs in double."""
    d = copy_library(tmp_path)
    src = d / "mrm_aci_f32.c"
    text = src.read_text()
    assert "expf(" in text
    src.write_text(text.replace("expf(", "(float)exp((double)", 1))
    return src


def _eval_findings(found: dict[str, list[str]]) -> list[str]:
    return [f for name, v in found.items() if name not in CASADI_ENTRIES for f in v]


def test_an_injected_double_is_found_in_the_calls(tmp_path):
    require("arm-none-eabi-gcc", "arm-none-eabi-nm", "arm-none-eabi-objdump")
    found = _eval_findings(cross.hidden_double(cross.compile_object(M4F, _with_double(tmp_path), tmp_path / "x.o")))
    assert {"call __aeabi_f2d", "call __aeabi_d2f", "call exp"} <= set(found), found


def test_an_injected_double_is_found_in_the_instructions(tmp_path):
    """On the M7 (FPv5-D16 has double hardware) the same cast is a vcvt.f64.f32 instruction, which the
    disassembly check reports."""
    require("arm-none-eabi-gcc", "arm-none-eabi-nm", "arm-none-eabi-objdump")
    found = _eval_findings(cross.hidden_double(cross.compile_object(M7, _with_double(tmp_path), tmp_path / "x.o")))
    assert any(f.startswith("instruction vcvt.f64.f32") for f in found), found
    assert not any("__aeabi" in f for f in found), found  # in hardware, not helpers
