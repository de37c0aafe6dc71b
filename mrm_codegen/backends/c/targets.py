"""Embedded targets of the generated C: the Cortex-M cores, their compiler flags and build files.

``generate --target cortex-m4f|cortex-m7`` writes, next to the host files, a CMake toolchain file
(``c/toolchain-<target>.cmake``) and a stand-alone Makefile (``c/<target>.mk``) for ``arm-none-eabi-gcc``.
The flags are fixed here once; the firmware runner (:mod:`mrm_codegen.backends.cross`) compiles with the
same ones, so what the resource report measures is what the Makefile builds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from mrm_codegen.backends.c.text import render
from mrm_codegen.options import Precision, TargetName


@dataclass(frozen=True)
class Target:
    name: str
    description: str
    #: the core and its floating-point unit: passed to every compile and link
    arch_flags: tuple[str, ...]
    #: the library precisions this core runs in hardware ("single" = float32, "double")
    precisions: tuple[Precision, ...]
    #: QEMU board with this core (mps2-an386: Cortex-M4, mps2-an500: Cortex-M7)
    qemu_machine: str
    #: core clock of the period estimate (a typical part of the class: STM32F4 168 MHz, STM32H7 400 MHz)
    clock_hz: float


#: ``host`` builds with the host compiler only (today's output); the others with arm-none-eabi-gcc.
#: The M4F's FPv4-SP has no double-precision instructions, so only the float32 library belongs on it;
#: the M7's FPv5-D16 has both.
TARGETS: dict[TargetName, Target | None] = {
    TargetName.HOST: None,
    TargetName.CORTEX_M4F: Target("cortex-m4f", "Arm Cortex-M4F (FPv4-SP, single precision only)",
                         ("-mcpu=cortex-m4", "-mthumb", "-mfpu=fpv4-sp-d16", "-mfloat-abi=hard"),
                         (Precision.SINGLE,), "mps2-an386", 168e6),
    TargetName.CORTEX_M7: Target("cortex-m7", "Arm Cortex-M7 (FPv5-D16, single and double precision)",
                        ("-mcpu=cortex-m7", "-mthumb", "-mfpu=fpv5-d16", "-mfloat-abi=hard"),
                        (Precision.SINGLE, Precision.DOUBLE), "mps2-an500", 400e6),
}

#: C flags of the target builds besides the core's (the Makefile's CFLAGS default); sections per
#: function so that a firmware's --gc-sections drops what it does not call
CFLAGS: tuple[str, ...] = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-ffunction-sections",
                           "-fdata-sections")
#: the cross toolchain's programs and the Debian packages that ship them (the error names the package)
CROSS_PREFIX = "arm-none-eabi-"
PACKAGES = {"gcc": "gcc-arm-none-eabi", "libm": "libnewlib-arm-none-eabi", "qemu": "qemu-system-arm"}


def target(name: str) -> Target | None:
    if name not in TARGETS:
        raise ValueError(f"unknown target {name!r}")
    return TARGETS[name]


def target_bases(t: Target, bases: Sequence[tuple[str, str]]) -> list[str]:
    """The generated libraries (``(precision, basename)``) that run on ``t``'s FPU."""
    return [b for prec, b in bases if prec in t.precisions]


def toolchain_file_name(t: Target) -> str:
    return f"toolchain-{t.name}.cmake"


def makefile_name(t: Target) -> str:
    return f"{t.name}.mk"


def emit_toolchain_cmake(t: Target) -> str:
    """CMake toolchain file: bare metal (``CMAKE_SYSTEM_NAME Generic``), arm-none-eabi-gcc, the core flags."""
    return render("toolchain.cmake.in", {
        "TARGET": t.name, "DESCRIPTION": t.description, "ARCH_FLAGS": " ".join(t.arch_flags),
        "SECTION_FLAGS": " ".join(f for f in CFLAGS if f.startswith("-f")), "CROSS": CROSS_PREFIX,
    })


def emit_target_makefile(t: Target, name: str, bases: Sequence[str], single: str | None) -> str:
    """Stand-alone GNU make rules: ``make -f <target>.mk`` builds ``lib<name>-<target>.a`` from ``bases``
    with arm-none-eabi-gcc; objects are named ``<base>.<target>.o`` so that they never mix with the host's."""
    rules = []
    for b in bases:
        extra = " -Wdouble-promotion" if b == single else ""
        rules += [f"{b}.{t.name}.o: {b}.c {b}.h", f"\t$(CC) $(ARCH_FLAGS) $(CFLAGS){extra} -c {b}.c -o $@", ""]
    return render("target.mk.in", {
        "TARGET": t.name, "DESCRIPTION": t.description, "LIB": f"lib{name}-{t.name}.a",
        "SOURCES": " ".join(f"{b}.c" for b in bases), "CROSS": CROSS_PREFIX,
        "ARCH_FLAGS": " ".join(t.arch_flags), "CFLAGS": " ".join(CFLAGS),
        "OBJS": " ".join(f"{b}.{t.name}.o" for b in bases), "OBJECT_RULES": "\n".join(rules),
    })


def target_files(t: Target, libraries: Sequence[tuple[str, str]]) -> dict[str, str]:
    """The build files of ``t`` (relative to the C folder) for the generated ``(precision, basename)``
    libraries; the libraries whose precision the core lacks in hardware are left out of its Makefile."""
    bases = target_bases(t, libraries)
    if not bases:
        raise ValueError(f"{t.name}: none of the generated precisions runs on it")
    single = next((b for prec, b in libraries if Precision.parse(prec, "precision") is Precision.SINGLE), None)
    name = libraries[0][1]
    return {toolchain_file_name(t): emit_toolchain_cmake(t),
            makefile_name(t): emit_target_makefile(t, name, bases, single)}


def target_manifest(t: Target, libraries: Sequence[tuple[str, str]]) -> dict:
    bases = target_bases(t, libraries)
    name = libraries[0][1]
    return {"name": t.name, "description": t.description, "compiler": f"{CROSS_PREFIX}gcc",
            "arch_flags": list(t.arch_flags), "cflags": list(CFLAGS),
            "libraries": [f"c/{b}.c" for b in bases],
            "make": f"c/{makefile_name(t)}", "static_library": f"lib{name}-{t.name}.a",
            "cmake_toolchain_file": f"c/{toolchain_file_name(t)}",
            "debian_packages": [PACKAGES["gcc"], PACKAGES["libm"]]}
