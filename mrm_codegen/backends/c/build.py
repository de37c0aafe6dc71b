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
    p, P = prefix, prefix.upper()
    n = step.outputs[0].size
    lit = CPrinter("double").literal
    L = ["/* main.c: example use of the generated controller (see " + basename + ".h); generated. */",
         "#include <math.h>", "#include <stdio.h>", "", f'#include "{basename}.h"', "",
         "/* the spec's reference (E23): q_d = offset + amplitude sin(2 pi t / period) */",
         f"static const double amplitude[{P}N_JOINTS] = {{{', '.join(lit(a) for a in amplitude)}}};",
         f"static const double offset[{P}N_JOINTS] = {{{', '.join(lit(o) for o in offset)}}};",
         f"static const double period = {lit(period)};", "",
         "static void reference(double t, double q[], double qd[], double qdd[])", "{",
         f"    const double w = {lit(2 * sp.pi)} / period;", "    int i;",
         f"    for (i = 0; i < {P}N_JOINTS; ++i) {{",
         "        q[i] = offset[i] + amplitude[i] * sin(w * t);",
         "        qd[i] = amplitude[i] * w * cos(w * t);",
         "        qdd[i] = -amplitude[i] * w * w * sin(w * t);",
         "    }", "}", "",
         "int main(void)", "{",
         f"    {p}params params;", f"    {p}state state;", f"    {p}meas meas;", f"    {p}ref ref;",
         f"    {p}output out;",
         f"    double q[{P}N_JOINTS], qd[{P}N_JOINTS], qdd[{P}N_JOINTS];",
         f"    double u_last[{P}N_JOINTS] = {{0.0}};",
         "    int k;", "    int status;", "",
         f"    {p}default_params(&params);",
         f"    for (k = 0; k < {n_steps}; ++k) {{",
         "        const double t = k * params.f.T;",
         "        reference(t, q, qd, qdd);"]
    for i in range(n):
        j = f"j{i + 1}_"
        L += [f"        ref.f.{j}q_d = q[{i}];", f"        ref.f.{j}qd_d = qd[{i}];",
              f"        ref.f.{j}qdd_d = qdd[{i}];", f"        meas.f.{j}q_link = q[{i}];",
              f"        meas.f.{j}theta_motor = params.f.{j}gear * q[{i}];",
              f"        meas.f.{j}tau_motor = u_last[{i}];"]
    L += ["        if (k == 0) {",
          f"            status = {p}aci_init(&params, &meas, &ref, &state);",
          f"            if (status != {P}OK) {{",
          f'                printf("init: %s\\n", {p}status_message(status));',
          "                return 1;", "            }", "        }",
          f"        status = {p}aci_step(&params, &state, &meas, &ref, &out);",
          f"        if (status != {P}OK) {{",
          f'            printf("step %d: %s\\n", k, {p}status_message(status));',
          "            return 1;", "        }",
          '        printf("t = %.6f s", t);']
    for i in range(n):
        L += [f"        u_last[{i}] = out.f.j{i + 1}_u;",
              f'        printf("  u{i + 1} = %+.6e Nm", out.f.j{i + 1}_u);']
    L += ['        printf("\\n");', "    }", "    return 0;", "}", ""]
    return "\n".join(L)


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
