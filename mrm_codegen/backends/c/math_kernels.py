"""The ``generate --math kernels`` functions written into the library instead of libm's: which C function
each replaces (:func:`symbols`) and their C text (:func:`source`).

exp and tan carry proven error bounds (``backends/exp_bound.py``, ``backends/tan_bound.py``,
docs/accuracy.md); fmin/fmax are exact.
"""

from __future__ import annotations

from mrm_codegen.backends import exp_bound, tan_bound
from mrm_codegen.backends.c import exp_kernel, tan_kernel
from mrm_codegen.backends.c.text import render

#: the manifest's error_budget.method: what the budgets assume of the elementary functions, libm and kernels
BUDGET_FUNCTIONS = {"libm": "libm exp/tan/atan/tanh",
                    "kernels": "exp and tan within the generated kernels' proven bounds (c.math), libm atan/tanh"}


def symbols(prefix: str) -> dict[str, str]:
    """IR function name → the kernel the C calls for it."""
    return {"exp": exp_kernel.kernel_name(prefix), "tan": tan_kernel.kernel_name(prefix),
            "fmin": f"{prefix}kernel_fmin", "fmax": f"{prefix}kernel_fmax"}


def manifest_entry(precisions: list[str]) -> dict[str, dict]:
    """The manifest's ``c.math``: each kernel with a proven bound, per precision."""
    return {"exp": exp_bound.manifest_entry(precisions), "tan": tan_bound.manifest_entry(precisions)}


def source(precision: str, prefix: str) -> list[str]:
    """Lines of every kernel for a library of ``precision`` with symbol ``prefix`` (after math.h)."""
    minmax = render("minmax_kernel.c.in", {"P": prefix, "CT": "double" if precision == "double" else "float",
                                           "FS": "" if precision == "double" else "f"})
    return ["#include <stdint.h>", "", *exp_kernel.kernel_source(precision, prefix), "",
            *tan_kernel.kernel_source(precision, prefix), "", *minmax.removesuffix("\n").split("\n"), ""]
