"""The ``atan``/``atanf`` kernel of the simulation's deterministic math: its constants and C text.

The simulation (``simulate/c_loop.py``) calls it instead of libm's atan, whose CPU-dispatched variants differ in the
last bit (docs/simulation.md, "Deterministic math"); the float32 controller's atanf (the (13) clamp) likewise. The
reduction (``templates/atan_kernel.c.in``) is the classic one with the break points 7/16, 11/16, 19/16, 39/16 and
c = 0, 1/2, 1, 3/2, inf, which leaves |t| <= 7/16; atan t by its Taylor polynomial, whose degree is the smallest
with a truncation below 0.05 u there (alternating series: the first omitted term bounds it). The constants are
correctly rounded with mpmath and printed as exact hexadecimal literals, so the C text is byte-reproducible.

Error: not proven like the exp and tan kernels; :data:`ERROR_ULP` is the a-priori estimate the tests assert
(``tests/simulate/test_sim_kernels.py``, against mpmath). The result rounds last at HI + s with |s| <= 0.35 |HI + s|
on the reduced branches (|atan t| <= 0.42 against atan a >= 0.41 at the break points) and s = the whole result on
the direct one; t carries at most 3 roundings (2u relative after the quotient: a - c and 2a - 1 are exact) and the
polynomial part (|t z P| <= 0.06 |t|) about 2 more: 0.5 ulp + 0.35 (3 u + 0.06 * 2 u) + LO's rounding, under 1.7
ulp; the direct branch 0.5 ulp + 0.06 * 3 u. Hence 2 ulp."""

from __future__ import annotations

from functools import cache

import mpmath as mp

from mrm_codegen.backends.c.exp_kernel import hex_literal
from mrm_codegen.backends.c.tan_kernel import _horner
from mrm_codegen.backends.c.text import render
from mrm_codegen.backends.exp_bound import FORMATS, _round
from mrm_codegen.options import Precision

#: largest |t| of the reduced argument
T_MAX = 7 / 16
#: (a < 2^TINY_LOG2: atan x = x; a >= 2^HUGE_LOG2: +-pi/2), per precision
LIMITS = {"double": (-27, 66), "single": (-13, 30)}
#: the a-priori error estimate in ulp of the result (docstring), asserted by the tests
ERROR_ULP = 2.0


def kernel_name(prefix: str) -> str:
    return f"{prefix}kernel_atan"


@cache
def degree_terms(precision: str) -> int:
    """Number of Taylor coefficients of (atan t - t)/t^3 = sum_k (-1)^k t^(2k-2)/(2k+1), k >= 1: the smallest whose
    first omitted term, relative to atan t >= t (1 - t^2/3), is below 0.05 u at |t| = 7/16."""
    u = mp.mpf(2) ** -(FORMATS[precision].mant + 1)
    with mp.workdps(40):
        t = mp.mpf(T_MAX)
        n = 1
        while t ** (2 * n + 2) / (2 * n + 3) / (1 - t * t / 3) > u / 20:
            n += 1
        return n


def constants(precision: str) -> dict[str, float]:
    """The arctangents of 1/2, 1 and 3/2 and pi/2 as HI + LO, and the Taylor coefficients, correctly rounded."""
    bits = FORMATS[precision].mant + 1
    out: dict[str, float] = {}
    with mp.workprec(300):
        for name, v in (("A0", mp.atan(mp.mpf("0.5"))), ("A1", mp.pi / 4), ("A2", mp.atan(mp.mpf("1.5"))),
                        ("PIO2", mp.pi / 2)):
            hi = _round(v, bits)
            out[f"{name}_HI"], out[f"{name}_LO"] = hi, _round(v - hi, bits)
        for k in range(1, degree_terms(precision) + 1):
            out[f"T{k}"] = _round(mp.mpf((-1) ** k) / (2 * k + 1), bits)
    return out


def kernel_source(precision: str, prefix: str) -> list[str]:
    """Lines of the kernel for a library of ``precision`` with symbol ``prefix`` (after math.h)."""
    fmt = FORMATS[precision]
    h = {k: hex_literal(v, fmt) for k, v in constants(precision).items()}
    tiny, huge = LIMITS[precision]
    n = degree_terms(precision)
    lit = lambda v: hex_literal(v, fmt)  # noqa: E731
    return render("atan_kernel.c.in", {
        "F": kernel_name(prefix), "CT": fmt.ctype,
        "FS": Precision.parse(precision, "precision").function_suffix,
        "TINY_LOG2": str(tiny), "HUGE_LOG2": str(huge), "TINY": lit(2.0 ** tiny), "HUGE": lit(2.0 ** huge),
        "DEGREE": str(2 * n + 1), "ZERO": lit(0.0), "ONE": lit(1.0), "TWO": lit(2.0), "THREE_HALVES": lit(1.5),
        "B0": lit(7 / 16), "B1": lit(11 / 16), "B2": lit(19 / 16), "B3": lit(39 / 16),
        **{k: h[k] for k in ("A0_HI", "A0_LO", "A1_HI", "A1_LO", "A2_HI", "A2_LO", "PIO2_HI", "PIO2_LO")},
        "POLY": _horner([h[f"T{k}"] for k in range(1, n + 1)]),
    }).removesuffix("\n").split("\n")
