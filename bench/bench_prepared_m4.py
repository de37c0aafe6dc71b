"""Benchmark of the prepared step on the Cortex-M4F (issue 15 item 3). Not a test; writes its section of
docs/benchmarks.md.

Instructions per flat-API step of the float32 library on QEMU (the Cortex-M4F target; the exact count per
call, as ``tools/firmware_report.py`` measures ``aci_step``: the test firmware brackets each call with
``fw_mark``), over the first ``--steps`` samples of the reference closed loop, for ``aci_step`` and for
``aci_step_prepared`` after one ``aci_prepare``, with libm (newlib) and with ``--math kernels``. The
prepared firmware is the project's test firmware with its step call replaced (the rest unchanged).

Usage: ``python bench/bench_prepared_m4.py [--steps N] [--out docs/benchmarks.md]``
(needs arm-none-eabi-gcc, newlib and qemu-system-arm; about two minutes).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from mrm_codegen.backends import cross, resources  # noqa: E402
from mrm_codegen.backends.c import targets  # noqa: E402
from mrm_codegen.backends.c.firmware import firmware_files  # noqa: E402
from mrm_codegen.generate import build_files  # noqa: E402
from mrm_codegen.pipeline.build import build_functions  # noqa: E402
from mrm_codegen.simulate.record import record_controller_inputs  # noqa: E402
from mrm_codegen.spec import shipped_spec_path  # noqa: E402
from mrm_codegen.validation import load_valid_spec  # noqa: E402

LIB, P = "mrm_aci_f32", "mrm_f32_"
START = "<!-- bench_prepared_m4: begin (this block is rewritten by bench/bench_prepared_m4.py) -->"
END = "<!-- bench_prepared_m4: end -->"


def prepared_main(text: str) -> str:
    """The test firmware's main with ``aci_step`` replaced by ``aci_step_prepared`` after one ``aci_prepare``."""
    call = f"(uint32_t){P}aci_step(&params, &state, &meas, &ref, &out)"
    init = f"    {P}default_params(&params);\n"
    head = "int main(void)\n{\n"
    if call not in text or init not in text or head not in text:
        raise SystemExit("bench_prepared_m4: the test firmware's main changed; update prepared_main")
    text = text.replace(call, f"(uint32_t){P}aci_step_prepared(&params, &prepared, &state, &meas, &ref, &out)")
    text = text.replace(init, init + f"    if ({P}aci_prepare(&params, &prepared) != {P.upper()}OK) {{\n"
                                     "        return 1;\n    }\n")
    return text.replace(head, head + f"    static {P}prepared prepared;\n", 1)


def measure(steps: int) -> dict[tuple[str, str], dict]:
    spec = load_valid_spec(None)
    step, _, _ = build_functions(spec)
    rec = record_controller_inputs(spec, steps)
    sizes = {name: step.port(name).size for name in ("state", "u", "diag")}
    t = targets.TARGETS["cortex-m4f"]
    out = {}
    with tempfile.TemporaryDirectory(prefix="mrm-bench-m4-") as tmp:
        for math in ("libm", "kernels"):
            files = build_files(spec, shipped_spec_path(), "single", shipped=True, math=math)
            for variant in ("aci_step", "aci_step_prepared"):
                work = Path(tmp) / f"{math}-{variant}"
                work.mkdir()
                for suffix in (".c", ".h"):
                    (work / f"{LIB}{suffix}").write_bytes(files[f"c/{LIB}{suffix}"])
                fw = firmware_files(t, LIB, P, "float")
                if variant == "aci_step_prepared":
                    fw["fw_main.c"] = prepared_main(fw["fw_main.c"])
                cross.write_sources(work, fw)
                objects = [cross.compile_object(t, work / f"{n}.c", work / f"{n}.o", ["-Werror"])
                           for n in (LIB, "fw_main", "fw_startup")]
                elf = cross.link(t, objects, work / "fw.ld", work / "fw.elf")
                out[(math, variant)] = resources.count_step_instructions(t, elf, rec.meas, rec.ref, f"{P}fw_mark",
                                                                         sizes, "float")
                print(math, variant, out[(math, variant)], flush=True)
    return out


def section(res: dict[tuple[str, str], dict], steps: int) -> str:
    base = res[("libm", "aci_step")]["instructions_max"]
    goal = 0.6 * base
    best = res[("kernels", "aci_step_prepared")]["instructions_max"]
    rows = [f"| {math} | `{variant}` | {r['instructions_min']:,} / {r['instructions_mean']:,.0f} / "
            f"{r['instructions_max']:,} | {r['m4_cycles_max']:,} | {r['instructions_max'] / base:.2f}x |"
            for (math, variant), r in res.items()]
    met = best <= goal

    def saved(math: str) -> int:
        return res[(math, "aci_step")]["instructions_max"] - res[(math, "aci_step_prepared")]["instructions_max"]
    return "\n".join([
        START, "", "## The prepared step on the Cortex-M4F (bench/bench_prepared_m4.py)", "",
        f"Written by `python bench/bench_prepared_m4.py` (not a timed test). {cross.toolchain_version()}, "
        f"{resources.qemu_version(targets.TARGETS['cortex-m4f'])}; the float32 library in the project's test "
        "firmware (`-mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard -O2`), each flat-API call counted "
        f"exactly on QEMU over the first {steps} samples of the reference closed loop (as "
        "`tools/firmware_report.py`); `aci_step_prepared` after one `aci_prepare`.", "",
        "| math | step | instructions (min / mean / max) | M4 cycle model, max | vs newlib `aci_step` |",
        "|---|---|---:|---:|---:|", *rows, "",
        f"- **float32 step on the M4F <= 0.6x its count with newlib: {'met' if met else 'NOT met'}** "
        f"(`--math kernels` + prepare {best:,} vs {base:,}, {best / base:.2f}x; the goal is {goal:,.0f}"
        + ("" if met else f", missed by {best - goal:,.0f} instructions") + "). The prepared step saves "
        f"{saved('libm'):,} instructions with newlib and {saved('kernels'):,} with the kernels: newlib's 2 "
        "`atanf`, the reciprocals (one `vdiv` each, 14 cycles) and the filter "
        "coefficients, and `check_params` (replaced by the params checksum: 32-bit FNV-1a rounds with a "
        "rotation, in four lanes, docs/embedded.md).", "", END])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--out", default=str(ROOT / "docs" / "benchmarks.md"))
    args = ap.parse_args()
    text = section(measure(args.steps), args.steps)
    path = Path(args.out)
    old = path.read_text()
    if START in old and END in old:
        head, rest = old.split(START, 1)
        new = head + text + rest.split(END, 1)[1]
    else:
        new = old.rstrip("\n") + "\n\n" + text + "\n"
    path.write_text(new)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
