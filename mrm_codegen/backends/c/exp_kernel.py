"""The inline ``exp``/``expf`` kernel of ``generate --math kernels``: its constants and its C text.

The constants (:func:`mrm_codegen.backends.exp_bound.constants`, correctly rounded with mpmath) are
printed as C99 hexadecimal literals, so the C text is exact and byte-reproducible. The error bound the
kernel is proven to meet is :func:`mrm_codegen.backends.exp_bound.bound_u` (docs/accuracy.md).
"""

from __future__ import annotations

import struct

import mpmath as mp

from mrm_codegen.backends.c.text import chunks, render
from mrm_codegen.backends.exp_bound import FORMATS, KERNEL, Format, bound_u, constants, table
from mrm_codegen.options import Precision


def hex_literal(v: float, fmt: Format) -> str:
    """``v`` as an exact C99 hexadecimal literal of ``fmt`` (its suffix included)."""
    if v == 0:
        return "0.0" + fmt.suffix
    mant, exp = float(v).hex().split("p")
    return mant.rstrip("0").rstrip(".") + "p" + exp + fmt.suffix


def table_bits(precision: str) -> list[int]:
    """The fast path's table: the bits of 2^(j/32) less j << (mant - 5), modulo the word size, so that adding
    the shifter's low bits k << (mant - 5) = (32 e + j) << (mant - 5) adds e to the exponent field."""
    fmt = FORMATS[precision]
    width = Precision.parse(precision, "precision").bits
    pack = "<Q" if width == 64 else "<I"
    unpack = "<d" if width == 64 else "<f"
    return [(struct.unpack(pack, struct.pack(unpack, t))[0] - (j << (fmt.mant - 5))) % (1 << width)
            for j, t in enumerate(table(precision))]


def kernel_name(prefix: str) -> str:
    return f"{prefix}kernel_exp"


def kernel_source(precision: str, prefix: str) -> list[str]:
    """Lines of the kernel (and its table) for a library of ``precision`` with symbol ``prefix``."""
    fmt, kp = FORMATS[precision], KERNEL[precision]
    c = constants(precision)
    h = {k: hex_literal(v, fmt) for k, v in c.items()}
    poly = h[f"C{kp.degree}"]
    for i in range(kp.degree - 1, 1, -1):
        poly = f"({h[f'C{i}']} + r * {poly})"
    poly = f"r * ({hex_literal(1.0, fmt)} + r * {poly})"
    kmax = int(abs(kp.xmin) / float(mp.log(2) / 32)) + 2
    ebias = (kmax + 64) // 32 + 1
    width = Precision.parse(precision, "precision").bits
    shift = 1.5 * 2.0 ** fmt.mant
    return render("exp_kernel.c.in", {
        "F": kernel_name(prefix), "P": prefix, "CT": fmt.ctype, "UT": fmt.uint, "MANT": str(fmt.mant),
        "BIAS": str(fmt.bias), "EMIN": str(fmt.emin), "EMAX": str(fmt.emax), "EFAST_LO": str(fmt.emin + 1),
        "UBITS": str(fmt.mant + 1), "BOUND_U": f"{bound_u(precision):.3g}", "DEGREE": str(kp.degree),
        "XMAX": h["XMAX"], "XMIN": h["XMIN"], "XMAX_DEC": repr(kp.xmax), "XMIN_DEC": repr(kp.xmin),
        "HALFMIN": str(-fmt.emin + fmt.mant + 1), "INV_LN2_32": h["INV_LN2_32"], "TMAX": str(kmax),
        "LN2_32_HI": h["LN2_32_HI"], "LN2_32_LO": h["LN2_32_LO"], "POLY": poly,
        "ZERO": hex_literal(0.0, fmt), "HALF": hex_literal(0.5, fmt), "MHALF": hex_literal(-0.5, fmt),
        "KBIAS": str(32 * ebias), "EBIAS": str(ebias),
        "TABLE": chunks([hex_literal(v, fmt) for v in table(precision)], 4, "    "),
        "TBITS": chunks([f"0x{b:0{width // 4}x}{'u' if width == 32 else 'ull'}" for b in table_bits(precision)],
                        4, "    "),
        "TSHIFT": str(fmt.mant - 5), "UBITSW": str(width),
        "FS": Precision.parse(precision, "precision").function_suffix,
        "FAST": hex_literal(kp.fast, fmt), "FAST_DEC": repr(kp.fast), "SHIFT": hex_literal(shift, fmt),
        "SHIFT_DEC": f"1.5 2^{fmt.mant}",
    }).removesuffix("\n").split("\n")
