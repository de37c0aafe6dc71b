"""Build files and the example program of the generated C: ``main.c``, the Makefile, ``CMakeLists.txt``."""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from mrm_codegen.backends.c.printer import CPrinter
from mrm_codegen.backends.c.text import render
from mrm_codegen.symbolic.ir import Function


def emit_main(step: Function, *, prefix: str, basename: str, amplitude: Sequence[float], offset: Sequence[float],
              period: float, n_steps: int = 8) -> str:
    """``main.c``: run the spec's reference trajectory through init + step for ``n_steps`` samples.

    The "plant" is ideal tracking (q_link = q_d, no torsion, tau_motor = the last command); the example
    shows the calling sequence, not closed-loop behaviour (that is ``mrm-codegen simulate``).
    """
    n = step.port("u").size
    lit = CPrinter("double").literal
    # ideal tracking: the link follows q_d, the motor the geared link, tau_motor the last command
    set_inputs: list[str] = []
    print_outputs: list[str] = []
    for i in range(n):
        j = f"j{i + 1}_"
        set_inputs += [f"        ref.f.{j}q_d = q[{i}];", f"        ref.f.{j}qd_d = qd[{i}];",
                       f"        ref.f.{j}qdd_d = qdd[{i}];", f"        meas.f.{j}q_link = q[{i}];",
                       f"        meas.f.{j}theta_motor = params.f.{j}gear * q[{i}];",
                       f"        meas.f.{j}tau_motor = u_last[{i}];"]
        print_outputs += [f"        u_last[{i}] = out.f.{j}u;", f'        printf("  u{i + 1} = %+.6e Nm", out.f.{j}u);']
    return render("main.c.in", {
        "BASENAME": basename, "P": prefix, "PU": prefix.upper(),
        "AMPLITUDE": ", ".join(lit(a) for a in amplitude), "OFFSET": ", ".join(lit(o) for o in offset),
        "PERIOD": lit(period), "TWO_PI": lit(2 * sp.pi), "N_STEPS": str(n_steps),
        "SET_INPUTS": set_inputs, "PRINT_OUTPUTS": print_outputs,
    })


def emit_makefile(basenames: Sequence[str], single: str | None) -> str:
    """GNU make: ``make`` builds ``lib<first>.a`` (all precisions) and the example ``main``; ``make shared``
    builds ``lib<first>.so`` from position-independent objects (``*.pic.o``)."""
    rules = []
    for b in basenames:
        extra = " -Wdouble-promotion" if b == single else ""
        for obj, pic in ((f"{b}.o", ""), (f"{b}.pic.o", " -fPIC")):
            rules += [f"{obj}: {b}.c {b}.h", f"\t$(CC) $(CFLAGS){extra}{pic} -c {b}.c -o $@", ""]
    return render("Makefile.in", {
        "NAME": basenames[0],
        "OBJS": " ".join(f"{b}.o" for b in basenames),
        "PIC_OBJS": " ".join(f"{b}.pic.o" for b in basenames),
        "OBJECT_RULES": "\n".join(rules),
    })


def emit_cmake(basenames: Sequence[str], single: str | None) -> str:
    """CMake package: static target ``<first>::<first>``, shared ``<first>::<first>_shared``, the example
    behind an option, ``install()`` with an exported target and ``<first>Config.cmake``."""
    name = basenames[0]
    options = ""
    if single:
        options = ('if(CMAKE_C_COMPILER_ID MATCHES "GNU|Clang")\n'
                   f"  set_source_files_properties({single}.c PROPERTIES COMPILE_OPTIONS -Wdouble-promotion)\n"
                   "endif()\n")
    return render("CMakeLists.txt.in", {
        "NAME": name,
        "UPPER": name.upper(),
        "SOURCES": " ".join(f"{b}.c" for b in basenames),
        "HEADERS": " ".join(f"{b}.h" for b in basenames),
        "SOURCE_OPTIONS": options,
    })
