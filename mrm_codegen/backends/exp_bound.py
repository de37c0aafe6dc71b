"""The numbers and the proven error bound of the generated ``exp``/``expf`` kernel (``--math kernels``).

The kernel (``backends/c/templates/exp_kernel.c.in``) writes x = k ln2/32 + r, k = 32 e + j, and returns
fl(T_j + fl(T_j q)) 2^e with T_j = fl(2^(j/32)) and q the Horner value of the Taylor polynomial of
exp(r) - 1. :func:`terms` follows docs/accuracy.md ("The exp kernel") term by term in the standard model
fl(a op b) = (a op b)(1 + d), |d| <= u (round to nearest, no overflow or underflow inside the kernel: every
intermediate is normal or exactly zero for a finite x inside the thresholds); mpmath evaluates each term at
60 digits and rounds it up, so the bound is a bound, not an estimate. A fused multiply-add the compiler may
contract only removes a rounding, which the bound already covers.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import mpmath as mp


@dataclass(frozen=True)
class KernelParams:
    p: int          # significand bits: u = 2^-p
    degree: int     # Taylor degree of exp(r) - 1
    hi_bits: int    # significant bits of LN2_32_HI (k HI exact for |k| < 2^(p - hi_bits))
    xmax: float     # largest x whose exp(x) rounds to a finite number
    xmin: float     # smallest x whose exp(x) exceeds half the smallest subnormal
    fast: float     # |x| <= fast: k in the shifter's range and every result normal with e inside the table trick


#: the two kernels; the thresholds are checked against mpmath in tests/backends/test_exp_kernel.py
KERNEL = {"double": KernelParams(53, 6, 32, float.fromhex("0x1.62e42fefa39efp+9"),
                                 float.fromhex("-0x1.74910d52d3051p+9"), 707.0),
          "single": KernelParams(24, 3, 9, float.fromhex("0x1.62e42ep+6"), float.fromhex("-0x1.9fe368p+6"), 86.0)}

@dataclass(frozen=True)
class Format:
    ctype: str
    suffix: str   # literal suffix
    uint: str
    mant: int     # stored fraction bits
    bias: int
    emin: int     # smallest normal exponent
    emax: int


FORMATS = {"double": Format("double", "", "uint64_t", 52, 1023, -1022, 1023),
           "single": Format("float", "F", "uint32_t", 23, 127, -126, 127)}


def _round(v: mp.mpf, bits: int) -> float:
    """``v`` rounded to nearest (ties to even) with ``bits`` significant bits, as a Python float."""
    with mp.workprec(200):
        e = int(mp.floor(mp.log(abs(v), 2)))
        scale = mp.mpf(2) ** (e - bits + 1)
        return float(mp.nint(v / scale) * scale)


def constants(precision: str) -> dict[str, float]:
    """The kernel's numbers for ``precision`` (printed by ``backends/c/exp_kernel.py``)."""
    fmt, kp = FORMATS[precision], KERNEL[precision]
    bits = fmt.mant + 1
    with mp.workprec(200):
        l32 = mp.log(2) / 32
        hi = _round(l32, kp.hi_bits)
        return {"LN2_32_HI": hi, "LN2_32_LO": _round(l32 - hi, bits), "INV_LN2_32": _round(1 / l32, bits),
                "XMAX": kp.xmax, "XMIN": kp.xmin,
                **{f"C{i}": _round(1 / mp.factorial(i), bits) for i in range(2, kp.degree + 1)}}


def table(precision: str) -> list[float]:
    """2^(j/32), j = 0..31, correctly rounded to ``precision``."""
    bits = FORMATS[precision].mant + 1
    with mp.workprec(200):
        return [_round(mp.mpf(2) ** (mp.mpf(j) / 32), bits) for j in range(32)]


#: the smallest subnormal; a subnormal result adds half of it (one final rounding) to the absolute error
#: (2^-1075 itself is not a double, hence the factor 1/2 wherever this is used)
SUBNORMAL_MIN = {"double": 2.0 ** -1074, "single": 2.0 ** -149}


@cache
def terms(precision: str) -> dict[str, float]:
    """Each term of the derivation for ``precision``; ``total_u`` is the relative bound in units of u."""
    kp = KERNEL[precision]
    c = constants(precision)
    with mp.workdps(60):
        u = mp.mpf(2) ** -kp.p
        l32 = mp.log(2) / 32
        kmax = mp.ceil(abs(mp.mpf(kp.xmin)) / l32) + 1           # |k| <= kmax
        lo = abs(mp.mpf(c["LN2_32_LO"]))
        eps_l = abs(mp.mpf(c["LN2_32_HI"]) + mp.mpf(c["LN2_32_LO"]) - l32)
        # k: t = fl(fl(32/ln2) x) off by <= |t|(2u + u^2); fl(t +- 1/2) by <= u (kmax + 1); then truncation
        dt = kmax * (2 * u + u * u) + (kmax + 1) * u
        r_ideal = l32 * (mp.mpf(1) / 2 + dt)                       # |x - k ln2/32|
        # r = fl(fl(x - k HI) - fl(k LO)): k HI exact; three roundings of magnitude <= r + 2 k LO; LO's error
        dr = 3 * u * (r_ideal + 2 * kmax * lo) + kmax * eps_l
        rr = r_ideal + dr                                          # |computed r|
        n = kp.degree
        trunc = rr ** (n + 1) / mp.factorial(n + 1) * mp.exp(rr)   # Lagrange remainder of exp(r) - 1
        gam = 2 * n * u / (1 - 2 * n * u)                          # Horner, degree n: gamma_2n sum |c_i| r^i
        horner = gam * (1 + u) * (mp.exp(rr) - 1)
        coef = u * (mp.exp(rr) - 1 - rr - rr ** 2 / 2)             # 1 and 1/2 are exact, 1/i! rounded (i >= 3)
        e_q = trunc + horner + coef
        q_max = mp.exp(rr) - 1 + e_q
        # y = fl(T + fl(T q)), T = 2^(j/32)(1 + dT): relative to 2^(j/32) exp(r)
        rel = (1 + u) ** 2 * (mp.exp(dr) + (e_q + q_max * u) * mp.exp(rr)) - 1
        # a tiny x makes r, q and T q subnormal: each of the 2n + 2 roundings then errs by at most half the
        # smallest subnormal in absolute terms, against y >= exp(-r) > 0.98
        rel += (2 * n + 2) * mp.mpf(SUBNORMAL_MIN[precision]) / 2 / mp.mpf("0.98")
        up = lambda v: float(mp.nstr(v / u * (1 + mp.mpf(10) ** -12), 17))  # noqa: E731  (rounded up)
        return {"k_max": float(kmax), "r_max": float(rr), "reduction_u": up(dr), "truncation_u": up(trunc),
                "horner_u": up(horner), "coefficients_u": up(coef), "total_u": up(rel)}


def bound_u(precision: str) -> float:
    """The kernel's relative error bound in units of u (2^-53 double, 2^-24 float), normal results; a
    subnormal result may add half of :data:`SUBNORMAL_MIN`. In ulp of the result: at most this number."""
    return terms(precision)["total_u"]


def manifest_entry(precisions: list[str]) -> dict:
    """The manifest's ``c.math.exp`` record of a ``--math kernels`` library."""
    return {"kernel": "generated inline (docs/accuracy.md, The exp kernel)",
            "relative_error_bound_u": {p: bound_u(p) for p in precisions},
            "subnormal_result": "adds at most half the smallest subnormal (2^-1075 double, 2^-150 float)"}
