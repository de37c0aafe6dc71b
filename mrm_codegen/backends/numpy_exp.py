"""exp for NumPy arrays with the same bits on every machine: the algorithm of the C exp kernel (``generate --math
kernels``, ``backends/c/exp_kernel.py``, its constants and table from :mod:`mrm_codegen.backends.exp_bound`), written
with NumPy's elementwise + − × and exact scalings only.

``np.exp`` is not machine-independent: NumPy dispatches float64 exp to an AVX-512 implementation on CPUs that have
it and to the C library's otherwise, and the two differ in the last bit for some arguments. Numbers that reach a
committed report are computed with this function instead (docs/reproducibility.md). Its error is the kernel's
proven bound (docs/accuracy.md, "The exp kernel"): the same reduction x = (32 e + j) ln2/32 + r, the same Taylor
polynomial in Horner form, the same correctly rounded table 2^(j/32); the scaling by 2^e is ``np.ldexp`` (exact,
one rounding for a subnormal result, as the kernel's two-factor product).
"""

from __future__ import annotations

import functools

import numpy as np

from mrm_codegen.backends.exp_bound import KERNEL, constants, table


@functools.cache
def _numbers() -> tuple[dict[str, float], np.ndarray]:
    return constants("double"), np.array(table("double"))


def exp(x: np.ndarray | float) -> np.ndarray:
    """exp(x) elementwise, float64: NaN → NaN, x > XMAX → +inf, x < XMIN → +0, else within the kernel's bound."""
    c, tab = _numbers()
    kp = KERNEL["double"]
    x = np.asarray(x, dtype=np.float64)
    inside = (x >= kp.xmin) & (x <= kp.xmax)
    xs = np.where(inside, x, 0.0)
    t = xs * c["INV_LN2_32"]
    k = np.trunc(t + np.where(t < 0.0, -0.5, 0.5))  # nearest integer, half away from 0 (as the kernel's wide path)
    r = (xs - k * c["LN2_32_HI"]) - k * c["LN2_32_LO"]  # k HI exact; |r| <= ln2/64 (1 + tiny)
    poly = np.full_like(r, c[f"C{kp.degree}"])
    for i in range(kp.degree - 1, 1, -1):
        poly = c[f"C{i}"] + r * poly
    q = r * (1.0 + r * poly)  # exp(r) - 1
    ki = k.astype(np.int64)
    tj = tab[ki & 31]
    y = tj + tj * q  # 2^(j/32) exp(r)
    out = np.ldexp(y, (ki >> 5).astype(np.int32))  # floor division: ki = 32 e + j with 0 <= j < 32
    out = np.where(inside, out, np.where(x > kp.xmax, np.inf, 0.0))
    return np.where(np.isnan(x), x, out)
