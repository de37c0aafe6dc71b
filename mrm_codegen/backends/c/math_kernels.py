"""The ``generate --math kernels`` functions written into the library instead of libm's: which C function
each replaces (:func:`symbols`) and their C text (:func:`source`); and the simulation's deterministic math
(:data:`DETERMINISTIC`), where every elementary function the compiled loop calls is a kernel
(:func:`deterministic_source`).

exp and tan carry proven error bounds (``backends/exp_bound.py``, ``backends/tan_bound.py``,
docs/accuracy.md); fmin/fmax are exact. The simulation's sin, cos, atan and tanh kernels (``sincos_kernel.py``,
``atan_kernel.py``, ``tanh_kernel.py``) have measured errors (docs/simulation.md, "Deterministic math").
"""

from __future__ import annotations

import re

from mrm_codegen.backends import exp_bound, tan_bound
from mrm_codegen.backends.c import atan_kernel, exp_kernel, sincos_kernel, tan_kernel, tanh_kernel
from mrm_codegen.backends.c.text import render
from mrm_codegen.options import MathLib, Precision

#: the manifest's error_budget.method: what the budgets assume of the elementary functions, libm and kernels
BUDGET_FUNCTIONS = {MathLib.LIBM: "libm exp/tan/atan/tanh",
                    MathLib.KERNELS: "exp and tan within the generated kernels' proven bounds (c.math), libm atan/tanh"}

#: the simulation's math mode (not a ``generate`` option): exp, tan, sin, cos, atan, tanh, fmin, fmax all kernels
#: of IEEE basic operations in a fixed order (tan's wide path gives NaN instead of calling libm), so the compiled
#: loop computes the same bits on every machine whatever libm variant the CPU selects
DETERMINISTIC = MathLib.DETERMINISTIC

#: functions with a kernel in double / in float under :data:`DETERMINISTIC`
_DETERMINISTIC_FUNCTIONS = {Precision.DOUBLE: ("exp", "tan", "sin", "cos", "atan", "tanh", "fmin", "fmax"),
                            Precision.SINGLE: ("exp", "tan", "atan", "fmin", "fmax")}


def symbols(prefix: str, mode: MathLib = MathLib.KERNELS, precision: Precision = Precision.DOUBLE
            ) -> dict[str, str]:
    """IR function name → the kernel the C calls for it (``mode``: ``kernels`` or :data:`DETERMINISTIC`)."""
    mode, precision = MathLib.parse(mode, "mode", internal=True), Precision.parse(precision, "precision")
    names = {"exp": exp_kernel.kernel_name(prefix), "tan": tan_kernel.kernel_name(prefix),
             "fmin": f"{prefix}kernel_fmin", "fmax": f"{prefix}kernel_fmax"}
    if mode is MathLib.KERNELS:
        return names
    if mode is not MathLib.DETERMINISTIC:
        raise ValueError(f"mode = {mode!r}: expected kernels or {DETERMINISTIC}")
    names.update({"sin": sincos_kernel.sin_name(prefix), "cos": sincos_kernel.cos_name(prefix),
                  "atan": atan_kernel.kernel_name(prefix), "tanh": tanh_kernel.kernel_name(prefix)})
    return {k: names[k] for k in _DETERMINISTIC_FUNCTIONS[precision]}


def manifest_entry(precisions: list[str]) -> dict[str, dict]:
    """The manifest's ``c.math``: each kernel with a proven bound, per precision."""
    return {"exp": exp_bound.manifest_entry(precisions), "tan": tan_bound.manifest_entry(precisions)}


def _minmax(precision: Precision, prefix: str) -> list[str]:
    return render("minmax_kernel.c.in", {"P": prefix, "CT": precision.c_type, "FS": precision.function_suffix}
                  ).removesuffix("\n").split("\n")


def source(precision: Precision | str, prefix: str) -> list[str]:
    """Lines of every kernel for a library of ``precision`` with symbol ``prefix`` (after math.h)."""
    precision = Precision.parse(precision, "precision")
    return ["#include <stdint.h>", "", *exp_kernel.kernel_source(precision, prefix), "",
            *tan_kernel.kernel_source(precision, prefix), "", *_minmax(precision, prefix), ""]


def deterministic_source(precision: Precision | str, prefix: str, text: str) -> list[str]:
    """Lines of the :data:`DETERMINISTIC` kernels that ``text`` (C printed with :func:`symbols`) calls, with the
    headers they need, in a fixed order (tanh calls exp, so exp comes with it); goes after math.h."""
    precision = Precision.parse(precision, "precision")
    sym = symbols(prefix, DETERMINISTIC, precision)
    used = {f for f, name in sym.items() if re.search(rf"\b{name}\(", text)}
    if "tanh" in used:
        used.add("exp")
    parts: list[list[str]] = []
    if "exp" in used:
        parts.append(exp_kernel.kernel_source(precision, prefix))
    if "tan" in used:
        parts.append(tan_kernel.kernel_source(precision, prefix, wide="nan"))
    if used & {"sin", "cos"}:
        parts.append(sincos_kernel.kernel_source(prefix))
    if "atan" in used:
        parts.append(atan_kernel.kernel_source(precision, prefix))
    if "tanh" in used:
        parts.append(tanh_kernel.kernel_source(prefix))
    if used & {"fmin", "fmax"}:
        parts.append(_minmax(precision, prefix))
    if not parts:
        return []
    head = ["#include <stdint.h>"] + (["#include <string.h>"] if used & {"sin", "cos"} else [])
    return [*head, ""] + [line for p in parts for line in [*p, ""]]
