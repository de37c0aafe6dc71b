"""The inline ``tan``/``tanf`` kernel of ``generate --math kernels``: its C text.

The constants (:func:`mrm_codegen.backends.tan_bound.constants`, correctly rounded with mpmath) are printed
as C99 hexadecimal literals, so the C text is exact and byte-reproducible. The error bound the kernel is
proven to meet is :func:`mrm_codegen.backends.tan_bound.bound_u` (docs/accuracy.md, "The tan kernel").
"""

from __future__ import annotations

from mrm_codegen.backends.c.exp_kernel import hex_literal
from mrm_codegen.backends.c.text import render
from mrm_codegen.backends.exp_bound import FORMATS
from mrm_codegen.backends.tan_bound import KERNEL, bound_u, constants, terms
from mrm_codegen.options import Precision


def kernel_name(prefix: str) -> str:
    return f"{prefix}kernel_tan"


def _horner(names: list[str]) -> str:
    poly = f"({names[-1]})" if names[-1].startswith("-") else names[-1]
    for n in reversed(names[:-1]):
        poly = f"({n} + z * {poly})"
    return poly


def _minus(literal: str) -> str:
    """``- literal`` without a double sign."""
    return f"+ {literal[1:]}" if literal.startswith("-") else f"- {literal}"


#: what the kernel does outside its proven domain (NaN, +-inf, |x| > fl(pi/2)): call libm's tan (``--math kernels``),
#: or give NaN without any libm call (the simulation's deterministic math, docs/simulation.md)
#: (a spelling of its own, not the ``--math`` option: both are builds with kernels) → whether it calls libm
WIDE = {"libm": True, "nan": False}


def kernel_source(precision: str, prefix: str, wide: str = "libm") -> list[str]:
    """Lines of the kernel for a library of ``precision`` with symbol ``prefix``; ``wide``: see :data:`WIDE`."""
    if wide not in WIDE:
        raise ValueError(f"wide = {wide!r}: expected one of {', '.join(WIDE)}")
    to_libm = WIDE[wide]
    fmt, kp = FORMATS[precision], KERNEL[precision]
    fs = Precision.parse(precision, "precision").function_suffix
    h = {k: hex_literal(v, fmt) for k, v in constants(precision).items()}
    return render("tan_kernel.c.in", {
        "F": kernel_name(prefix), "CT": fmt.ctype, "FS": fs,
        "WIDE_DOC": f"go to libm's tan{fs}" if to_libm else "give NaN (no libm call)",
        "WIDE": f"tan{fs}(x)" if to_libm else f"({fmt.ctype})NAN",
        "UBITS": str(fmt.mant + 1), "BOUND_U": f"{bound_u(precision):.3g}",
        "P1_DEC": repr(constants(precision)["P1"]), "TINY_LOG2": str(kp.tiny_log2),
        "TINY_U": f"{terms(precision)['tiny_u']:.2g}", "SIN_DEGREE": str(2 * kp.n_sin + 1),
        "COS_DEGREE": str(2 * kp.n_cos),
        "P1": h["P1"], "MINUS_P2": _minus(h["P2"]), "MINUS_P3": _minus(h["P3"]), "PIO4": h["PIO4"], "TINY": h["TINY"],
        "ZERO": hex_literal(0.0, fmt), "ONE": hex_literal(1.0, fmt),
        "PS": _horner([h[f"S{i}"] for i in range(1, kp.n_sin + 1)]),
        "PC": _horner([h[f"C{i}"] for i in range(1, kp.n_cos + 1)]),
    }).removesuffix("\n").split("\n")
