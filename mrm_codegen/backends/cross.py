"""The cross toolchain (arm-none-eabi-gcc, newlib) and QEMU: finding them, compiling for a Cortex-M target,
reading the objects back (symbols, disassembly, sizes, stack) and running a program under emulation.

A missing tool is a :class:`MissingTool` (a :class:`UserError`) naming the Debian package that ships it,
so that a command needing it prints one line and exits 2 instead of a traceback. ``generate --target``
does not need them to write the sources: :func:`missing_for_measurement` tells it which one is missing,
and it then records its resource report as not measured.
"""

from __future__ import annotations

import pathlib
import re
import shutil
import subprocess
from collections.abc import Mapping, Sequence

import numpy as np

from mrm_codegen.backends.c.firmware import INPUT, OUTPUT, FirmwareRun, decode_outputs, encode_inputs, firmware_files
from mrm_codegen.backends.c.targets import CFLAGS, CROSS_PREFIX, PACKAGES, Target
from mrm_codegen.errors import UserError


class MissingTool(UserError):
    """A tool of the cross build is not installed: ``tool`` (the program, or newlib's ``libm.a``) and the
    Debian ``package`` that ships it."""

    def __init__(self, what: str, tool: str, package: str, message: str) -> None:
        self.tool = tool
        self.package = package
        super().__init__(f"{what}: {message}; install the Debian package {package}")


def tool(name: str, package: str, what: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise MissingTool(what, name, package, f"{name} not found")
    return path


def cross_gcc(what: str) -> str:
    """arm-none-eabi-gcc, after checking that newlib's libm is there (a bare compiler links no math)."""
    gcc = tool(f"{CROSS_PREFIX}gcc", PACKAGES["gcc"], what)
    libm = subprocess.run([gcc, "-print-file-name=libm.a"], capture_output=True, text=True).stdout.strip()
    if not pathlib.Path(libm).is_absolute() or not pathlib.Path(libm).exists():
        raise MissingTool(what, "libm.a", PACKAGES["libm"], f"newlib's libm.a not found for {CROSS_PREFIX}gcc")
    return gcc


def binutil(name: str, what: str) -> str:
    return tool(f"{CROSS_PREFIX}{name}", PACKAGES["gcc"], what)


def qemu(what: str) -> str:
    return tool("qemu-system-arm", PACKAGES["qemu"], what)


#: the binutils the resource report reads the objects with (:mod:`mrm_codegen.backends.resources`)
MEASUREMENT_BINUTILS = ("nm", "objdump", "size")


def missing_for_measurement(what: str) -> MissingTool | None:
    """The first tool the resource report needs (the cross compiler with newlib's libm, its binutils,
    QEMU) that is not installed, or None when all are. In the order a build uses them, so the note names
    the package to install first."""
    try:
        cross_gcc(what)
        for name in MEASUREMENT_BINUTILS:
            binutil(name, what)
        qemu(what)
    except MissingTool as exc:
        return exc
    return None


#: what the resource report needs, as the manifest's not-measured entry names it
RESOURCE_TOOLS = (f"{CROSS_PREFIX}gcc", "newlib's libm", "qemu-system-arm")


def not_measured_entry(t: Target, missing: MissingTool) -> dict[str, str]:
    """The manifest's ``target.resources_not_measured``: the missing tool, its package, the note
    ``generate`` prints, and how to measure."""
    return {"missing": missing.tool, "debian_package": missing.package, "note": str(missing),
            "to_measure": f"run `mrm-codegen generate --target {t.name}` again on a machine with "
                          f"{', '.join(RESOURCE_TOOLS)}"}


def toolchain_version(what: str = "cross toolchain") -> str:
    """The first line of ``arm-none-eabi-gcc --version`` (Debian's carries the package version)."""
    out = subprocess.run([cross_gcc(what), "--version"], capture_output=True, text=True).stdout
    return out.splitlines()[0].strip()


def _run(cmd: Sequence[str], cwd: pathlib.Path) -> str:
    res = subprocess.run(list(cmd), capture_output=True, text=True, cwd=cwd)
    if res.returncode != 0:
        raise RuntimeError(f"failed: {' '.join(cmd)}\n{res.stdout}{res.stderr}")
    return res.stdout


def compile_object(t: Target, source: pathlib.Path, out: pathlib.Path, extra: Sequence[str] = ()) -> pathlib.Path:
    """``<source>`` → ``<out>`` with the target's flags (those of its Makefile) plus ``extra``."""
    gcc = cross_gcc(t.name)
    _run([gcc, *t.arch_flags, *CFLAGS, *extra, f"-I{source.parent}", "-c", str(source), "-o", str(out)],
         out.parent)
    return out


def link(t: Target, objects: Sequence[pathlib.Path], script: pathlib.Path, out: pathlib.Path,
         extra: Sequence[str] = ()) -> pathlib.Path:
    """A bare-metal program: the project's startup and linker script, newlib's libm and libc (for errno),
    no C runtime start files (the startup sets up memory and the FPU)."""
    gcc = cross_gcc(t.name)
    _run([gcc, *t.arch_flags, "-nostartfiles", "--specs=nosys.specs", f"-T{script}", "-Wl,--gc-sections",
          *extra, *map(str, objects), "-lm", "-lc", "-lgcc", "-o", str(out)], out.parent)
    return out


def undefined_symbols(obj: pathlib.Path) -> list[str]:
    """The symbols ``obj`` uses but does not define (what it calls in libm, libgcc, libc)."""
    out = _run([binutil("nm", "nm"), "--undefined-only", "--format=posix", str(obj)], obj.parent)
    return sorted({line.split()[0] for line in out.splitlines() if line.strip()})


def disassembly(obj: pathlib.Path) -> str:
    return _run([binutil("objdump", "objdump"), "-d", "--no-show-raw-insn", str(obj)], obj.parent)


#: the run-time helpers of software double arithmetic: ARM EABI (__aeabi_dadd, __aeabi_f2d, __aeabi_i2d,
#: __aeabi_cdcmple, ...) and libgcc's generic names (__adddf3, __muldf3, __extendsfdf2, __truncdfsf2, ...)
_SOFT_DOUBLE = re.compile(r"^__aeabi_(?:d\w+|f2d|u?i2d|u?l2d|cd\w+)$|^__(?!aeabi)\w*df\w*$")
#: the double functions of math.h a float library must not call (it calls their f-suffixed forms)
_DOUBLE_LIBM = frozenset("exp expm1 log log1p pow sqrt sin cos tan asin acos atan atan2 sinh cosh tanh fabs "
                         "floor ceil fmod fmin fmax hypot cbrt erf".split())
#: VFP arithmetic and conversions; with a d register operand they work on a double
_VFP_ARITH = re.compile(r"^v(?:add|sub|mul|nmul|div|fma|fms|fnma|fnms|mla|mls|nmla|nmls|neg|abs|sqrt|cmp|cmpe"
                        r"|cvt\w*|rint\w*|max\w*|min\w*|sel\w*)\b")
_D_REGISTER = re.compile(r"\bd(?:[0-9]|[12][0-9]|3[01])\b")


def _is_double_symbol(name: str) -> bool:
    return bool(_SOFT_DOUBLE.match(name)) or name in _DOUBLE_LIBM


_FUNCTION = re.compile(r"^[0-9a-f]+ <([^>]+)>:$")
_TARGET = re.compile(r"<([^>+]+)(?:\+0x[0-9a-f]+)?>")


def hidden_double(path: pathlib.Path) -> dict[str, list[str]]:
    """What in an object or program computes in double, per function (one line per finding): calls of
    soft-double helpers and double libm functions (relocations of an object, ``bl <target>`` of a linked
    program) and double-precision VFP instructions (an ``.f64`` type, or an arithmetic instruction on a
    d register). Moves, loads and pushes of d registers are not findings: the compiler saves and copies
    pairs of float registers through them. Functions without a finding are left out."""
    out = _run([binutil("objdump", "objdump"), "-dr", "--no-show-raw-insn", str(path)], path.parent)
    found: dict[str, set[str]] = {}
    fn = "?"
    for raw in out.splitlines():
        line = raw.strip()
        m = _FUNCTION.match(line)
        if m:
            fn = m.group(1)
            continue
        parts = line.split("\t")
        if len(parts) >= 2 and " R_ARM_" in parts[0]:  # a relocation of the instruction above
            if _is_double_symbol(parts[-1].strip()):
                found.setdefault(fn, set()).add(f"call {parts[-1].strip()}")
            continue
        if len(parts) < 2 or not parts[0].endswith(":"):
            continue
        mnemonic, operands = parts[1].strip(), " ".join(parts[2:])
        t = _TARGET.search(operands)
        if mnemonic.startswith("b") and t and _is_double_symbol(t.group(1)):
            found.setdefault(fn, set()).add(f"call {t.group(1)}")
        elif ".f64" in mnemonic or (_VFP_ARITH.match(mnemonic) and _D_REGISTER.search(operands.split(";")[0])):
            found.setdefault(fn, set()).add(f"instruction {mnemonic} {operands}".rstrip())
    return {name: sorted(v) for name, v in found.items()}


def defined_symbols(path: pathlib.Path) -> dict[str, tuple[str, int]]:
    """name → (type letter, size) of the symbols ``path`` defines (arm-none-eabi-nm -S)."""
    out = _run([binutil("nm", "nm"), "--defined-only", "-S", "--format=posix", str(path)], path.parent)
    symbols = {}
    for line in out.splitlines():
        f = line.split()
        if len(f) >= 2:
            symbols[f[0]] = (f[1], int(f[3], 16) if len(f) >= 4 else 0)
    return symbols


def run_qemu(t: Target, elf: pathlib.Path, cwd: pathlib.Path, timeout: float = 120.0,
             extra: Sequence[str] = ()) -> str:
    """Run ``elf`` on ``t``'s QEMU board with semihosting (files relative to ``cwd``, console on stdout);
    the program's exit status (semihosting SYS_EXIT) is QEMU's. Returns stdout; raises RuntimeError on a
    non-zero exit."""
    cmd = [qemu(t.name), "-M", t.qemu_machine, "-nographic", "-monitor", "none", "-serial", "none",
           "-semihosting-config", "enable=on,target=native", *extra, "-kernel", str(elf)]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=cwd)
    if res.returncode != 0:
        raise RuntimeError(f"QEMU exit {res.returncode}: {' '.join(cmd)}\n{res.stdout[-2000:]}{res.stderr}")
    return res.stdout


def write_sources(folder: pathlib.Path, files: Mapping[str, str]) -> None:
    for name, text in files.items():
        (folder / name).write_text(text, encoding="utf-8")


def build_firmware(t: Target, cdir: pathlib.Path, basename: str, prefix: str, work: pathlib.Path,
                   real: str = "float", extra: Sequence[str] = ()) -> pathlib.Path:
    """The test firmware (:mod:`mrm_codegen.backends.c.firmware`) for library ``basename`` of the C folder
    ``cdir``, built in ``work`` with the target's flags and -Werror; returns the ELF. The objects are
    kept (``<name>.o``, with ``-fstack-usage`` files ``<name>.su`` and call graphs ``<name>.ci``)."""
    work.mkdir(parents=True, exist_ok=True)
    for suffix in (".c", ".h"):
        shutil.copy(cdir / f"{basename}{suffix}", work / f"{basename}{suffix}")
    write_sources(work, firmware_files(t, basename, prefix, real))
    flags = ["-Werror", "-fstack-usage", "-fcallgraph-info=su", *extra]
    objects = [compile_object(t, work / f"{name}.c", work / f"{name}.o", flags)
               for name in (basename, "fw_main", "fw_startup")]
    return link(t, objects, work / "fw.ld", work / "fw.elf", [f"-Wl,-Map={work / 'fw.map'}"])


def run_firmware(t: Target, elf: pathlib.Path, sizes: dict[str, int], meas: np.ndarray, ref: np.ndarray,
                 state: np.ndarray | None = None, real: str = "float", timeout: float = 120.0,
                 extra: Sequence[str] = ()) -> FirmwareRun:
    """Stream ``meas``/``ref`` (and, for replay, ``state``) per step through the firmware on QEMU (the
    library's C type ``real``); ``extra`` QEMU options."""
    work = elf.parent
    (work / INPUT).write_bytes(encode_inputs(meas, ref, state, real))
    (work / OUTPUT).unlink(missing_ok=True)
    run_qemu(t, elf, work, timeout, extra)
    return decode_outputs((work / OUTPUT).read_bytes(), meas.shape[0], sizes, state is not None, real)
