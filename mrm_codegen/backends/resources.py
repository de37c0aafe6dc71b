"""Resource report of a generated library on a Cortex-M target, read from the test firmware
(:func:`mrm_codegen.backends.cross.build_firmware`): flash and RAM per function and in total, the
worst-case stack over the call graph, the libm functions used, and the instructions one step executes
on QEMU, with the share of the control period they take at a stated cycles-per-instruction model.

Deterministic for one toolchain and QEMU version (both recorded): sizes and stack come from the objects,
the instruction count from an exact trace of the emulated program, not from a timer.
"""

from __future__ import annotations

import os
import pathlib
import re
import subprocess
import tempfile
import threading
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from mrm_codegen.backends import cross
from mrm_codegen.backends.c.targets import Target
from mrm_codegen.backends.stack import call_graph, operands, reachable, reglist, stack_usage, worst_stack

#: nm type letters: code and constants live in flash, initialised data in both, zeroed data in RAM
_FLASH, _DATA, _BSS = "TtRrWw", "Dd", "Bb"
#: the math.h functions (float and double forms) a library may call
MATH = frozenset(f"{name}{s}" for name in ("exp", "expm1", "log", "log1p", "pow", "sqrt", "sin", "cos", "tan",
                                            "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh", "fabs",
                                            "floor", "ceil", "fmod", "fmin", "fmax", "hypot", "cbrt", "erf")
                 for s in ("", "f"))


def _sizes_by_function(elf: pathlib.Path, names: set[str]) -> dict[str, dict[str, int]]:
    sym = cross.defined_symbols(elf)
    out: dict[str, dict[str, int]] = {}
    for name in sorted(names & sym.keys()):
        kind, size = sym[name]
        region = "flash" if kind in _FLASH else "data" if kind in _DATA else "bss" if kind in _BSS else None
        if region and size:
            out[name] = {"bytes": size, "region": region}
    return out


def _sections(obj: pathlib.Path) -> dict[str, int]:
    """.text/.rodata/.data/.bss totals of an object (the -ffunction-sections pieces summed)."""
    out = subprocess.run([cross.binutil("size", "size"), "-A", str(obj)], capture_output=True, text=True,
                         check=True).stdout
    tot = {".text": 0, ".rodata": 0, ".data": 0, ".bss": 0}
    for line in out.splitlines():
        f = line.split()
        if len(f) >= 2 and f[1].isdigit():
            for sec in tot:
                if f[0] == sec or f[0].startswith(sec + "."):
                    tot[sec] += int(f[1])
    return tot


# ------------------------------------------------------------------------------------- instructions

def _qemu_one_insn_per_tb(t: Target) -> list[str]:
    """QEMU's option that ends every translation block after one instruction, so that the exec trace
    has one line per executed instruction: -singlestep up to 8.0, -one-insn-per-tb from 8.1."""
    out = subprocess.run([cross.qemu(t.name), "--version"], capture_output=True, text=True).stdout
    m = re.search(r"version (\d+)\.(\d+)", out)
    new = m is not None and (int(m.group(1)), int(m.group(2))) >= (8, 1)
    return ["-one-insn-per-tb"] if new else ["-singlestep"]


def qemu_version(t: Target) -> str:
    out = subprocess.run([cross.qemu(t.name), "--version"], capture_output=True, text=True).stdout
    return out.splitlines()[0].strip()


def _instructions(elf: pathlib.Path) -> dict[int, tuple[str, str, int]]:
    """address → (mnemonic, operands, size in bytes) of every instruction of the program."""
    rows = []
    for raw in cross.disassembly(elf).splitlines():
        parts = raw.strip().split("\t")
        if len(parts) >= 2 and parts[0].endswith(":") and not parts[1].startswith("."):
            try:
                rows.append((int(parts[0][:-1], 16), parts[1].strip(), operands(parts[2:])))
            except ValueError:
                continue
    rows.sort()
    return {a: (m, o, (rows[k + 1][0] - a) if k + 1 < len(rows) else 4) for k, (a, m, o) in enumerate(rows)}


def m4_cycles(mnemonic: str, ops: str, taken: bool) -> int:
    """Cycles of one Cortex-M4 instruction (Arm Cortex-M4 TRM, Table 3-1 and the FPU table) with zero wait
    states: loads and stores 2 (not paired), a taken branch, call or return 3 (pipeline refill 1 to 3:
    taken as 2), divide 12 (its worst case), VDIV/VSQRT 14, VMLA-type 3, VLDM/VPUSH 1 + registers."""
    m = mnemonic.split(".")[0]
    n = len(reglist(ops)) if "{" in ops else 0
    if m in ("vdiv", "vsqrt"):
        return 14
    if m in ("vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms"):
        return 3
    if m in ("vldr", "vstr"):
        return 2
    if m in ("vpush", "vpop") or m.startswith(("vldm", "vstm")):
        return 1 + sum(2 if r.startswith("d") else 1 for r in reglist(ops))
    if m == "vmov" and ops.count("r") >= 2 and "," in ops:
        return 2
    if m in ("push", "pop", "stmdb") or m.startswith(("ldm", "stm")):
        return 1 + n + (2 if "pc" in ops else 0)
    if m in ("ldrd", "strd"):
        return 3
    if m.startswith(("ldr", "str")):
        return 2
    if m in ("sdiv", "udiv"):
        return 12
    if m in ("mla", "mls"):
        return 2
    if m in ("bl", "blx", "bx") or (m.startswith(("b", "cb")) and taken and m not in ("bic", "bfi", "bfc")):
        return 3
    return 1


def count_between_marks(t: Target, elf: pathlib.Path, mark: str, launch: Callable[[list[str]], object],
                        histogram: dict[int, int] | None = None) -> tuple[list[int], list[int]]:
    """Instructions and Cortex-M4 cycles (:func:`m4_cycles`) from each odd call of ``mark`` to the next,
    counted exactly: ``launch(qemu_options)`` runs ``elf`` with QEMU executing one instruction per
    translation block and logging every block it executes (``-d exec,nochain``), so the log has one line
    per executed instruction. The log goes through a pipe and is counted as it comes (about 0.6 MB per
    controller step); a count runs from the opening mark's entry to the closing mark's, so it includes
    the mark's ``bx lr`` and the ``bl`` to the closing mark. ``histogram``: if given, each counted
    instruction's address is tallied in it (:func:`instructions_by_function`)."""
    mark_pc = cross_address(elf, mark)
    insns = _instructions(elf)
    fifo = elf.parent / "fw_trace.fifo"
    fifo.unlink(missing_ok=True)
    os.mkfifo(fifo)
    counts: list[int] = []
    cycles: list[int] = []
    state: dict = {"in": False, "n": 0, "c": 0, "prev": None}

    def consume() -> None:
        with open(fifo, encoding="ascii", errors="replace") as log:
            for line in log:
                if not line.startswith("Trace"):
                    continue
                pc = int(line.split("[", 1)[1].split("/", 2)[1], 16)
                prev = state["prev"]
                if state["in"] and prev is not None:
                    mnemonic, ops, size = insns.get(prev, ("?", "", 2))
                    state["c"] += m4_cycles(mnemonic, ops, pc != prev + size)
                state["prev"] = pc
                if pc == mark_pc:
                    if state["in"]:
                        counts.append(state["n"])
                        cycles.append(state["c"])
                    state.update({"in": not state["in"], "n": 0, "c": 0})
                if state["in"]:
                    state["n"] += 1
                    if histogram is not None:
                        histogram[pc] = histogram.get(pc, 0) + 1

    reader = threading.Thread(target=consume)
    reader.start()
    try:
        launch([*_qemu_one_insn_per_tb(t), "-d", "exec,nochain", "-D", str(fifo)])
    finally:
        if reader.is_alive() and not counts and state["prev"] is None:
            with open(fifo, "w"):  # QEMU never opened the pipe: open it once so that the reader returns
                pass
        reader.join()
        fifo.unlink(missing_ok=True)
    return counts, cycles


def instructions_by_function(elf: pathlib.Path, histogram: dict[int, int]) -> dict[str, int]:
    """The tallied addresses of :func:`count_between_marks` summed per function symbol of ``elf`` (largest
    first): where the instructions of a step go (library code, libm, the marks)."""
    out = subprocess.run([cross.binutil("nm", "nm"), "--defined-only", "-S", "--format=posix", str(elf)],
                         capture_output=True, text=True, check=True).stdout
    spans = []
    for line in out.splitlines():
        f = line.split()
        if len(f) >= 4 and f[1] in "Tt":
            a = int(f[2], 16) & ~1
            spans.append((a, a + int(f[3], 16), f[0]))
    spans.sort()
    per: dict[str, int] = {}
    for pc, n in histogram.items():
        name = next((nm for a, b, nm in spans if a <= pc < b), "?")
        per[name] = per.get(name, 0) + n
    return dict(sorted(per.items(), key=lambda kv: -kv[1]))


def count_step_instructions(t: Target, elf: pathlib.Path, meas: np.ndarray, ref: np.ndarray, mark: str,
                            sizes: dict[str, int], real: str = "float",
                            histogram: dict[int, int] | None = None) -> dict[str, float]:
    """Instructions and M4 cycles per controller step, min/mean/max over the given steps: the firmware
    brackets each ``aci_step`` call by calls of ``mark`` (:func:`count_between_marks`; the count includes
    the mark's return, the call's argument set-up and the ``bl`` to the closing mark: a few instructions)."""
    counts, cycles = count_between_marks(
        t, elf, mark, lambda extra: cross.run_firmware(t, elf, sizes, meas, ref, real=real, extra=extra), histogram)
    if len(counts) != meas.shape[0]:
        raise RuntimeError(f"trace: {len(counts)} steps bracketed by {mark} for {meas.shape[0]} steps")
    return {"instructions_min": min(counts), "instructions_mean": round(float(np.mean(counts)), 1),
            "instructions_max": max(counts), "m4_cycles_max": max(cycles), "steps": len(counts)}


def cross_address(elf: pathlib.Path, name: str) -> int:
    out = subprocess.run([cross.binutil("nm", "nm"), "--defined-only", str(elf)], capture_output=True, text=True,
                         check=True).stdout
    for line in out.splitlines():
        f = line.split()
        if len(f) == 3 and f[2] == name:
            return int(f[0], 16) & ~1  # a Thumb function's symbol has bit 0 set in some tools
    raise ValueError(f"{elf}: no symbol {name}")


# ------------------------------------------------------------------------------------------ report

#: functions newlib's tanf reaches only for |x| >= 2^7 * pi/2 (Payne-Hanek argument reduction); the
#: generated code clamps its tan argument to at most fl(atan(c_F tau_clamp)) <= 1.5706743 < pi/2 (E9,
#: docs/decisions.md; NaN inputs are refused before), so the stack without them is the one the
#: controller can reach; the bound over every path is reported too
LARGE_ARGUMENT_ONLY = frozenset({"__kernel_rem_pio2f", "__kernel_rem_pio2"})


def resource_report(t: Target, elf: pathlib.Path, library: str, prefix: str, meas: np.ndarray, ref: np.ndarray,
                    sizes: dict[str, int], period_s: float, real: str = "float") -> dict:
    """The resource entry of one library on ``t`` from its test firmware ``elf`` (built by
    :func:`cross.build_firmware` in its own folder, which holds the objects and ``.su`` files):
    ``meas``/``ref`` are the steps the instruction count runs."""
    work = elf.parent
    entries = [f"{prefix}aci_step", f"{prefix}aci_init", f"{prefix}default_params", f"{prefix}check_params"]
    calls, frames, indirect = call_graph(elf)
    su = stack_usage([work / f"{library}.su"])
    used = reachable(entries, calls)
    if any(indirect[f] for f in used):
        raise ValueError(f"indirect calls in {sorted(f for f in used if indirect[f])}: the stack bound needs them")
    for f, (size, _) in su.items():  # the disassembly's frame bound agrees with gcc where both exist
        if f in frames and frames[f] != size:
            raise ValueError(f"{f}: prologue {frames[f]} bytes, -fstack-usage {size}")
    scaffold = set(cross.defined_symbols(work / "fw_main.o")) | set(cross.defined_symbols(work / "fw_startup.o"))
    elf_sym = cross.defined_symbols(elf)
    functions = _sizes_by_function(elf, used)
    objects = {name: {"bytes": size, "region": "flash" if kind in "Rr" else "data" if kind in _DATA else "bss"}
               for name, (kind, size) in sorted(elf_sym.items())
               if kind in "RrDdBb" and size and name not in scaffold}
    lib_defined = set(cross.defined_symbols(work / f"{library}.o"))
    libm = sorted(s for s in cross.undefined_symbols(work / f"{library}.o") if s in MATH)
    flash = sum(v["bytes"] for v in functions.values()) + sum(
        v["bytes"] for v in objects.values() if v["region"] in ("flash", "data"))
    ram = sum(v["bytes"] for v in objects.values() if v["region"] in ("data", "bss"))
    step_stack, step_path = worst_stack(entries[0], calls, frames, su)
    clamped = {f: (set() if f in LARGE_ARGUMENT_ONLY else calls[f] - LARGE_ARGUMENT_ONLY) for f in calls}
    step_stack_clamped, path_clamped = worst_stack(entries[0], clamped, frames, su)
    init_stack, init_path = worst_stack(entries[1], calls, frames, su)
    # the bound from the reset handler (startup + main + the library) against the depth the run reached
    # in the painted RAM: the static analysis must not undercount
    su_all = stack_usage(sorted(work.glob("*.su")))
    run_bound, _ = worst_stack("Reset_Handler", clamped, frames, su_all)
    measured = cross.run_firmware(t, elf, sizes, meas, ref, real=real).stack_used
    if measured > run_bound:
        raise ValueError(f"stack: the run reached {measured} bytes, the call-graph bound is {run_bound}")
    count = count_step_instructions(t, elf, meas, ref, f"{prefix}fw_mark", sizes, real)
    budget = period_s * t.clock_hz
    return {
        "target": t.name, "library": f"c/{library}.c", "toolchain": cross.toolchain_version(t.name),
        "qemu": qemu_version(t), "flags": [*t.arch_flags, "-std=c99", "-O2", "-ffunction-sections",
                                           "-fdata-sections", "-Wl,--gc-sections"],
        "object_sections": _sections(work / f"{library}.o"),
        "linked": {
            "what": "the functions a firmware reaches from aci_step, aci_init, default_params and check_params "
                    "(library and newlib: libm, memcpy/memset, errno), and the data objects linked with them; "
                    "flash = code + constants + initialised data, ram = initialised + zeroed data",
            "flash_bytes": flash, "ram_bytes": ram,
            "library_code_bytes": sum(v["bytes"] for f, v in functions.items() if f in lib_defined),
            "newlib_code_bytes": sum(v["bytes"] for f, v in functions.items() if f not in lib_defined),
            "functions": functions, "objects": objects,
        },
        "stack": {
            "method": "per function gcc -fstack-usage (library) or the sum of its pushes and sp adjustments "
                      "(newlib, from the disassembly; equal to -fstack-usage where both exist), along the "
                      "deepest path of the call graph read from the program's bl/b targets; no indirect "
                      "calls, no recursion (a cycle raises)",
            "step_bytes": step_stack, "step_path": step_path,
            "step_bytes_tan_argument_clamped": step_stack_clamped, "step_path_tan_argument_clamped": path_clamped,
            "init_bytes": init_stack, "init_path": init_path, "recursion": False,
            "whole_run_measured_bytes": measured, "whole_run_bound_tan_argument_clamped": run_bound,
            "whole_run": "the test firmware from its reset handler (startup, main and the library): the depth "
                         "reached, read from RAM painted before main, against the call-graph bound",
        },
        "libm": libm,
        "step": {
            **count, "method": "QEMU one instruction per translation block with -d exec,nochain: every executed "
                               "instruction logged, counted between two calls of a marker around aci_step",
            "period_s": period_s, "clock_hz": t.clock_hz,
            "cpi_model": CPI_MODEL[t.name],
            "share_of_period_cpi_1": round(count["instructions_max"] / budget, 4),
            "share_of_period_cycle_model": round(count["m4_cycles_max"] / budget, 4),
        },
    }


#: what the two period shares assume (share = instructions x CPI / clock / period)
CPI_MODEL = {
    "cortex-m4f": "share_of_period_cpi_1: one cycle per instruction (a lower bound); "
                  "share_of_period_cycle_model: the Cortex-M4 cycle table of m4_cycles (TRM timings, zero wait "
                  "states: code in flash with the ART accelerator hitting, or in RAM; loads 2, taken branches 3, "
                  "VDIV/VSQRT 14) summed over the traced instructions",
    "cortex-m7": "share_of_period_cpi_1: one cycle per instruction (dual issue not credited, caches or TCM "
                 "hitting); share_of_period_cycle_model: the Cortex-M4 table, an upper estimate for the M7",
}

#: steps of the instruction count in ``generate --target`` (the trace logs ~0.4 MB per step)
COUNT_STEPS = 20


def target_resources(t: Target, sources: Mapping[str, str], libraries: Sequence[tuple[str, str, str]],
                     sizes: dict[str, int], meas: np.ndarray, ref: np.ndarray, period_s: float) -> dict[str, dict]:
    """Per library ``(basename, prefix, C type)`` that runs on ``t``: its :func:`resource_report`, with
    the test firmware built from ``sources`` (file name → text) in a temporary folder."""
    out = {}
    with tempfile.TemporaryDirectory(prefix="mrm-fw-") as tmp:
        cdir = pathlib.Path(tmp) / "c"
        cdir.mkdir()
        cross.write_sources(cdir, sources)
        for basename, prefix, real in libraries:
            elf = cross.build_firmware(t, cdir, basename, prefix, pathlib.Path(tmp) / basename, real)
            rep = resource_report(t, elf, basename, prefix, meas, ref, sizes, period_s, real)
            out[basename] = rep
    return out
