"""Resource report (issue 11, item 4): flash/RAM per function and in total, worst-case stack over the
call graph (no recursion), the libm functions, and instructions per step counted on QEMU. The goals
(stack <= 1 KiB, flash <= 24 kB, step <= 10 % of the period on the M4F) are reported in docs/embedded.md,
not asserted here; what is tested is that the measurements are right and reproducible."""

from __future__ import annotations

import pytest
from firmware_cases import CDIR, M4F, require

from mrm_codegen.backends import cross, resources, stack
from mrm_codegen.backends.c.firmware import firmware_files, ideal_tracking_inputs
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.validation import load_valid_spec

pytestmark = [pytest.mark.slow, pytest.mark.cross]

SIZES = {"state": 62, "u": 2, "diag": 34}


@pytest.fixture(scope="module")
def firmware(tmp_path_factory):
    require("arm-none-eabi-gcc", "qemu-system-arm")
    spec = load_valid_spec(None)
    step, _, _ = build_functions(spec)
    assert {name: step.port(name).size for name in SIZES} == SIZES
    meas, ref = ideal_tracking_inputs(step, spec.reference.amplitude, spec.reference.offset, spec.reference.period,
                                      spec.model.gear, spec.controller.sample_period, 5)
    elf = cross.build_firmware(M4F, CDIR, "mrm_aci_f32", "mrm_f32_", tmp_path_factory.mktemp("fw"))
    report = resources.resource_report(M4F, elf, "mrm_aci_f32", "mrm_f32_", meas, ref, SIZES,
                                       spec.controller.sample_period)
    return {"elf": elf, "report": report, "meas": meas, "ref": ref}


def test_report_is_consistent(firmware):
    r = firmware["report"]
    linked = r["linked"]
    # the linked control path is smaller than the whole library object (CasADi entries, components dropped)
    sections = r["object_sections"]
    assert linked["library_code_bytes"] < sections[".text"]
    assert sections[".data"] == 0 and sections[".bss"] == 0  # no mutable globals in the library
    assert {"mrm_f32_aci_step", "mrm_f32_step_eval", "expf", "tanf", "atanf"} <= set(linked["functions"])
    assert "mrm_f32_u1" not in linked["functions"]  # a CasADi entry: not on the firmware's path
    assert r["libm"] == sorted(r["libm"]) and {"expf", "tanf", "atanf"} <= set(r["libm"])
    assert not any(name in ("exp", "tan", "atan") for name in r["libm"])  # float forms only
    st = r["stack"]
    assert st["step_path"][0] == "mrm_f32_aci_step" and st["step_bytes"] >= st["step_bytes_tan_argument_clamped"]
    assert st["recursion"] is False and st["init_bytes"] > 0
    s = r["step"]
    assert s["instructions_min"] <= s["instructions_mean"] <= s["instructions_max"] < s["m4_cycles_max"]
    assert 0 < s["share_of_period_cpi_1"] < s["share_of_period_cycle_model"]
    assert r["toolchain"].startswith("arm-none-eabi-gcc") and r["qemu"].startswith("QEMU")


def test_disassembly_frames_agree_with_gcc(firmware):
    """The frame bound used for newlib's functions gives gcc's -fstack-usage value on every library
    function (checked inside resource_report too), so it is trusted where gcc's is missing."""
    calls, frames, _ = stack.call_graph(firmware["elf"])
    su = stack.stack_usage([firmware["elf"].parent / "mrm_aci_f32.su"])
    both = [f for f in su if f in frames]
    assert len(both) >= 5
    assert all(frames[f] == su[f][0] for f in both), {f: (frames[f], su[f]) for f in both}


def test_recursion_is_refused():
    calls = {"a": {"b"}, "b": {"c"}, "c": {"a"}}
    with pytest.raises(ValueError, match="recursion: a -> b -> c -> a"):
        stack.worst_stack("a", calls, {"a": 8, "b": 8, "c": 8}, {})
    assert stack.worst_stack("a", {"a": {"b", "c"}, "b": {"c"}, "c": set()}, {"a": 8, "b": 16, "c": 4}, {}) == \
        (28, ["a", "b", "c"])


def test_recursion_in_a_compiled_program_is_found(tmp_path):
    require("arm-none-eabi-gcc")
    src = tmp_path / "rec.c"
    src.write_text("int f(int n);\nint f(int n) { return n > 0 ? n * f(n - 1) + f(n - 2) : 1; }\n")
    obj = cross.compile_object(M4F, src, tmp_path / "rec.o", ["-O1", "-fno-optimize-sibling-calls"])
    calls, frames, _ = stack.call_graph(obj)
    with pytest.raises(ValueError, match="recursion: f -> f"):
        stack.worst_stack("f", calls, frames, {})


def test_instruction_count_is_exact_and_reproducible(firmware):
    """Two runs give the same counts; a step of the same inputs (the repeated first sample) costs the same
    on each repetition after the first few (the state settles into the same branches)."""
    args = (M4F, firmware["elf"], firmware["meas"], firmware["ref"], "mrm_f32_fw_mark", SIZES)
    assert resources.count_step_instructions(*args) == resources.count_step_instructions(*args)


def test_instruction_count_of_a_known_loop(tmp_path):
    """The trace counts what runs: from one mark's entry to the next, the mark's bx lr, movs, a loop of
    100 x (subs, bne) and the bl to the closing mark are 1 + 1 + 200 + 1 = 203 instructions."""
    require("arm-none-eabi-gcc", "qemu-system-arm")
    files = firmware_files(M4F, "k", "k_", "float")
    cross.write_sources(tmp_path, {"fw_startup.c": files["fw_startup.c"], "fw.ld": files["fw.ld"], "main.c": (
        "void k_mark(void);\n"
        "__attribute__((noinline)) void k_mark(void) { __asm__ volatile(\"\" ::: \"memory\"); }\n"
        "int main(void);\n"
        "int main(void) {\n    k_mark();\n"
        "    __asm__ volatile(\"movs r0, #100\\n1:\\n\\tsubs r0, #1\\n\\tbne 1b\" ::: \"r0\", \"cc\");\n"
        "    k_mark();\n    return 0;\n}\n")})
    objs = [cross.compile_object(M4F, tmp_path / f"{n}.c", tmp_path / f"{n}.o") for n in ("main", "fw_startup")]
    elf = cross.link(M4F, objs, tmp_path / "fw.ld", tmp_path / "k.elf")
    counts, cycles = resources.count_between_marks(M4F, elf, "k_mark",
                                                   lambda extra: cross.run_qemu(M4F, elf, tmp_path, extra=extra))
    assert counts == [203], counts
    # bx lr 3, movs 1, subs 1 x 100, bne taken 3 x 99 and untaken 1, bl 3
    assert cycles == [3 + 1 + 100 + 3 * 99 + 1 + 3], cycles


def test_docs_resource_section_measured_the_committed_sources():
    """docs/embedded.md's resource section names the sha256 prefixes of the generated/c it measured; a
    regenerated library makes it stale (run `python tools/firmware_report.py --write`)."""
    import hashlib

    from firmware_cases import ROOT

    text = (ROOT / "docs" / "embedded.md").read_text()
    begin = text.index("<!-- BEGIN resources")
    section = text[begin:text.index("<!-- END resources -->")]
    for p in sorted(CDIR.glob("mrm_aci*.[ch]")):
        stamp = f"`{p.name}` {hashlib.sha256(p.read_bytes()).hexdigest()[:16]}"
        assert stamp in section, f"resources of docs/embedded.md stale for {p.name}: tools/firmware_report.py --write"
