"""The ``tanh`` kernel of the simulation's deterministic math (double only; the plant's sgn smoothing
tanh(v/v_s)): its constants and C text.

The simulation (``simulate/c_loop.py``) calls it instead of libm's tanh, whose CPU-dispatched variants differ in the
last bit (docs/simulation.md, "Deterministic math"). Below SMALL the Taylor polynomial (alternating with decreasing
terms for |a| < pi/2: the first omitted term bounds the truncation; its degree the smallest below 0.05 u); from
SMALL on 1 - 2/(exp(2a) + 1) with the exp kernel (``templates/tanh_kernel.c.in``). The coefficients are correctly
rounded with mpmath (exact rationals from the Bernoulli numbers) and printed as exact hexadecimal literals.

Error: not proven like the exp and tan kernels; :data:`ERROR_ULP` is the a-priori estimate the tests assert
(``tests/simulate/test_sim_kernels.py``, against mpmath). Polynomial branch: a + a z P with |a z P| <= 0.1 a, the last
addition 0.5 ulp, the correction's roundings (about 3 u) scaled by 0.1: under 1 ulp. Exponential branch: e = exp(2a)
within the exp kernel's 2.21 u, e + 1 and 2/(e + 1) one rounding each: y = 2/(e + 1) <= 0.49 within
(2.21 e/(e + 1) + 2) u relative, so 1 - y (>= 0.51, ulp u there) within 0.49 (0.75 * 2.21 + 2) + 0.5 ulp ~ 2.3 ulp at
SMALL, falling to 0.5 ulp as y -> 0. Hence 2.5 ulp.
"""

from __future__ import annotations

from functools import cache

import mpmath as mp

from mrm_codegen.backends.c import exp_kernel
from mrm_codegen.backends.c.exp_kernel import hex_literal
from mrm_codegen.backends.c.tan_kernel import _horner
from mrm_codegen.backends.c.text import render
from mrm_codegen.backends.exp_bound import FORMATS, _round

#: a < SMALL: the polynomial; a >= BIG: 1 (2 exp(-2a) < 2^-54 from a = 19.06 on)
SMALL, BIG = 0.5625, 22.0
TINY_LOG2 = -27
#: the a-priori error estimate in ulp of the result (docstring), asserted by the tests
ERROR_ULP = 2.5


def kernel_name(prefix: str) -> str:
    return f"{prefix}kernel_tanh"


def _coefficient(k: int) -> mp.mpf:
    """c_k of tanh x = sum_k c_k x^(2k - 1): 2^(2k) (2^(2k) - 1) B_(2k) / (2k)!"""
    return mp.mpf(2) ** (2 * k) * (mp.mpf(2) ** (2 * k) - 1) * mp.bernoulli(2 * k) / mp.factorial(2 * k)


@cache
def degree_terms() -> int:
    """Number of coefficients c_2, c_3, ... of (tanh a - a)/a^3 in z = a^2: the smallest whose first omitted term,
    relative to tanh a >= 0.9 a, is below 0.05 u at a = SMALL."""
    u = mp.mpf(2) ** -53
    with mp.workdps(40):
        a = mp.mpf(SMALL)
        n = 1
        while abs(_coefficient(n + 2)) * a ** (2 * n + 2) / mp.mpf("0.9") > u / 20:
            n += 1
        return n


def constants() -> dict[str, float]:
    with mp.workprec(300):
        return {f"T{k}": _round(_coefficient(k + 1), 53) for k in range(1, degree_terms() + 1)}


def kernel_source(prefix: str) -> list[str]:
    """Lines of the kernel with symbol ``prefix``; it calls the exp kernel of the same prefix (defined before it)."""
    fmt = FORMATS["double"]
    h = {k: hex_literal(v, fmt) for k, v in constants().items()}
    n = degree_terms()
    return render("tanh_kernel.c.in", {
        "F": kernel_name(prefix), "EXP": exp_kernel.kernel_name(prefix), "TINY_LOG2": str(TINY_LOG2),
        "TINY": hex_literal(2.0 ** TINY_LOG2, fmt), "SMALL": hex_literal(SMALL, fmt), "SMALL_DEC": repr(SMALL),
        "BIG": hex_literal(BIG, fmt), "BIG_DEC": repr(BIG), "DEGREE": str(2 * n + 1),
        "POLY": _horner([h[f"T{k}"] for k in range(1, n + 1)]),
    }).removesuffix("\n").split("\n")
