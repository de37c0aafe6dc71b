"""The ``sin``/``cos`` kernels of the simulation's deterministic math (double only): their constants and C text.

The simulation (``simulate/c_loop.py``) calls these instead of libm's, whose CPU-dispatched variants differ in the
last bit (docs/simulation.md, "Deterministic math"). x = n pi/2 + r by a Cody-Waite reduction with four parts of
pi/2 (``templates/sincos_kernel.c.in``), valid for |x| <= 2^20; then the tan kernel's Taylor polynomials of sin and
cos (``backends/tan_bound.py``, truncation below 0.05 u on |r| <= pi/4). The constants are correctly rounded with
mpmath and printed as exact hexadecimal literals, so the C text is byte-reproducible.

Error: not proven like the exp and tan kernels; :data:`ERROR_ULP` is the a-priori estimate the tests assert
(``tests/simulate/test_sim_kernels.py``, against mpmath): the reduction carries r = x - n pi/2 to about 2^-120 absolute
(|n| < 2^20, the four parts' error 2^-152 n), far below u |r| for every double in range; sin r = hi + (hi z PS +
lo (1 - z/2)) rounds last at hi + small (|small| <= 0.11 |hi|): 0.5 ulp plus the correction's few roundings
(about 4 u) scaled by 0.11/sin(pi/4)/(pi/4) and the ulp's binade (up to 2 ulp per u): about 1 ulp, plus the
polynomial's truncation (0.05 u); cos r = w + ((1 - w - z/2) + (z^2 PC2 - hi lo)) with w = fl(1 - z/2) and its
rounding error recovered exactly: 0.5 ulp plus z/2's rounding (<= 0.16 u) plus the few roundings of
|z^2 PC2| <= 0.016. Hence 1.5 ulp with room to spare.
"""

from __future__ import annotations

import mpmath as mp

from mrm_codegen.backends.c.exp_kernel import hex_literal
from mrm_codegen.backends.c.tan_kernel import _horner
from mrm_codegen.backends.c.text import render
from mrm_codegen.backends.exp_bound import FORMATS, _round
from mrm_codegen.backends.tan_bound import KERNEL as TAN_KERNEL
from mrm_codegen.backends.tan_bound import constants as tan_constants

#: |x| <= 2^XMAX_LOG2 is reduced, beyond it NaN; |n| <= 2^20 2/pi + 1/2 < 2^N_LOG2, so n P_i (P_i of PART_BITS bits)
#: is exact
XMAX_LOG2, N_LOG2, PART_BITS = 20, 20, 33
#: |x| < 2^TINY_LOG2: sin x = x and cos x = 1 after rounding (x^2/6 and x^2/2 below half an ulp)
TINY_LOG2 = -27
#: the a-priori error estimate in ulp of the result (docstring), asserted by the tests
ERROR_ULP = 1.5


def sin_name(prefix: str) -> str:
    return f"{prefix}kernel_sin"


def cos_name(prefix: str) -> str:
    return f"{prefix}kernel_cos"


def constants() -> dict[str, float]:
    """pi/2 = P1 + P2 + P3 + P4 (P1..P3 rounded to 33 bits, P4 to 53) and fl(2/pi)."""
    with mp.workprec(400):
        rest = mp.pi / 2
        parts = {}
        for k in range(1, 4):
            parts[f"P{k}"] = _round(rest, PART_BITS)
            rest -= mp.mpf(parts[f"P{k}"])
        parts["P4"] = _round(rest, 53)
        return {**parts, "INV_PIO2": _round(2 / mp.pi, 53)}


def kernel_source(prefix: str) -> list[str]:
    """Lines of both kernels (and their shared reduction) with symbol ``prefix``; needs math.h, string.h, stdint.h."""
    fmt, kp = FORMATS["double"], TAN_KERNEL["double"]
    c = {k: hex_literal(v, fmt) for k, v in constants().items()}
    t = {k: hex_literal(v, fmt) for k, v in tan_constants("double").items()}
    return render("sincos_kernel.c.in", {
        "P": prefix, "XMAX_LOG2": str(XMAX_LOG2), "XMAX": hex_literal(2.0 ** XMAX_LOG2, fmt),
        "TINY_LOG2": str(TINY_LOG2), "TINY": hex_literal(2.0 ** TINY_LOG2, fmt), "PART_BITS": str(PART_BITS),
        "N_LOG2": str(N_LOG2), "SIN_DEGREE": str(2 * kp.n_sin + 1), "COS_DEGREE": str(2 * kp.n_cos),
        "INV_PIO2": c["INV_PIO2"], "SHIFT": hex_literal(1.5 * 2.0 ** 52, fmt),
        **{f"P{k}": c[f"P{k}"] for k in range(1, 5)},
        "PS": _horner([t[f"S{i}"] for i in range(1, kp.n_sin + 1)]),
        "PC2": _horner([t[f"C{i}"] for i in range(2, kp.n_cos + 1)]),
    }).removesuffix("\n").split("\n")
