"""The generated exp kernel (``generate --math kernels``) against its proven bound (docs/accuracy.md).

Reference: the bulk (>= 10^6 points per precision) is NumPy's ``exp`` in x86-64 long double (64-bit
significand, glibc ``expl`` within 1 ulp = 2^-63 relative): 2^10 times finer than the double u = 2^-53, and
that error is added to the tolerance. A subset and every edge is checked against mpmath at 30 digits, which
also checks the long-double reference itself. The kernel is compiled into a shared library and called on
NumPy arrays through ctypes.
"""

from __future__ import annotations

import ctypes

import mpmath as mp
import numpy as np
import pytest

from mrm_codegen.backends import exp_bound, toolchain
from mrm_codegen.backends.c import exp_kernel
from mrm_codegen.backends.exp_bound import KERNEL, SUBNORMAL_MIN, bound_u, terms

DT = {"double": np.float64, "single": np.float32}
CT = {"double": ctypes.c_double, "single": ctypes.c_float}
N_BULK = 1_000_000
#: the long-double reference's own relative error (glibc expl: < 1 ulp of a 64-bit significand)
REF_REL = 2.0 ** -62

pytestmark = [pytest.mark.compile,
              pytest.mark.skipif(np.finfo(np.longdouble).nmant < 63,
                                reason="the bulk reference needs an x87 80-bit long double")]


@pytest.fixture(scope="module", params=["double", "single"])
def kernel(request):
    prec = request.param
    ct = "double" if prec == "double" else "float"
    src = "\n".join(["#include <math.h>", "#include <stdint.h>", *exp_kernel.kernel_source(prec, "t_"),
                     f"void t_exp_array(const {ct}* x, {ct}* y, long n)",
                     "{", "    for (long i = 0; i < n; ++i) {", "        y[i] = t_kernel_exp(x[i]);", "    }", "}", ""])
    lib = ctypes.CDLL(str(toolchain.compile_shared({"kexp.c": src}, f"kexp_{prec}")))
    f = lib.t_exp_array
    ptr = np.ctypeslib.ndpointer(DT[prec], flags="C_CONTIGUOUS")
    f.argtypes = [ptr, ptr, ctypes.c_long]

    def call(x):
        x = np.ascontiguousarray(x, dtype=DT[prec])
        y = np.empty_like(x)
        f(x, y, x.size)
        return y
    return prec, call


def _points(prec: str, n: int) -> np.ndarray:
    """Uniform over the finite domain (both paths), log-uniform near 0 (both signs), around the points where k
    changes ((k + 1/2) ln2/32, a few ulp either side)."""
    kp, dt = KERNEL[prec], DT[prec]
    rng = np.random.default_rng(15)
    a = rng.uniform(kp.xmin, kp.xmax, n // 2)
    b = np.exp(rng.uniform(np.log(1e-30), np.log(kp.xmax), n // 4)) * rng.choice([-1.0, 1.0], n // 4)
    k = rng.integers(int(kp.xmin * 32 / np.log(2)), int(kp.xmax * 32 / np.log(2)), n - n // 2 - n // 4)
    c = ((k + 0.5) * (np.log(2) / 32)).astype(dt)
    c = c + rng.integers(-4, 5, c.size) * np.spacing(c)
    return np.concatenate([a, b, c]).astype(dt)


def _edges(prec: str) -> np.ndarray:
    kp, dt = KERNEL[prec], DT[prec]
    fi = np.finfo(dt)
    xs = [0.0, -0.0, fi.tiny, -fi.tiny, fi.smallest_subnormal, -fi.smallest_subnormal, fi.eps, -fi.eps,
          kp.xmax, kp.xmin, kp.fast, -kp.fast, np.log(fi.tiny), 1.0, -1.0, np.log(2) / 64, -np.log(2) / 64, 0.5, -0.5]
    xs += [float(np.log(fi.tiny)) - s for s in (0.1, 1.0, 5.0, 10.0)]  # subnormal results
    base = np.array(xs, dtype=dt)
    near = [np.nextafter(base, dt(np.inf)), np.nextafter(base, dt(-np.inf))]
    return np.concatenate([base, *near]).astype(dt)


def _check(prec: str, x: np.ndarray, y: np.ndarray, ref: np.ndarray) -> float:
    """Assert the bound pointwise; returns the largest relative error of normal results in units of u."""
    u = np.longdouble(2.0 ** -KERNEL[prec].p)
    err = np.abs(y.astype(np.longdouble) - ref)
    tol = (np.longdouble(bound_u(prec)) * u + np.longdouble(REF_REL)) * ref + np.longdouble(SUBNORMAL_MIN[prec]) / 2
    bad = err > tol
    assert not bad.any(), f"{prec}: x = {x[bad][:5]!r}: exp = {y[bad][:5]!r}, reference {ref[bad][:5]!r}"
    normal = ref >= np.finfo(DT[prec]).tiny
    return float(np.max(err[normal] / ref[normal]) / u)


def test_bulk_within_the_proven_bound(kernel):
    prec, call = kernel
    kp = KERNEL[prec]
    x = _points(prec, N_BULK)
    x = x[(x >= kp.xmin) & (x <= kp.xmax)]
    assert x.size > 0.99 * N_BULK
    measured = _check(prec, x, call(x), np.exp(x.astype(np.longdouble)))
    assert measured <= bound_u(prec)
    assert measured > 0.4  # the check can see an error: the kernel is not exact (and the test not vacuous)


def test_edges_and_subset_against_mpmath(kernel):
    prec, call = kernel
    kp = KERNEL[prec]
    x = np.concatenate([_edges(prec), _points(prec, 3000)])
    x = x[(x >= kp.xmin) & (x <= kp.xmax)]
    y = call(x)
    with mp.workdps(30):
        ref = np.array([mp.exp(mp.mpf(float(v))) for v in x], dtype=object)
        ref_ld = np.array([np.longdouble(mp.nstr(v, 25)) for v in ref])
        # the bulk reference agrees with mpmath within its stated error
        ld = np.exp(x.astype(np.longdouble))
        assert np.all(np.abs(ld - ref_ld) <= np.longdouble(REF_REL) * ref_ld)
    _check(prec, x, y, ref_ld)


def test_special_values(kernel):
    prec, call = kernel
    kp, dt = KERNEL[prec], DT[prec]
    fi = np.finfo(dt)
    y = call(np.array([np.nan, -np.nan, np.inf, -np.inf, 0.0, -0.0, fi.max, -fi.max,
                       np.nextafter(dt(kp.xmax), dt(np.inf)), np.nextafter(dt(kp.xmin), dt(-np.inf))], dt))
    assert np.isnan(y[:2]).all()
    assert y[2] == np.inf and y[3] == 0.0 and not np.signbit(y[3])
    assert y[4] == 1.0 and y[5] == 1.0
    assert y[6] == np.inf and y[7] == 0.0
    assert y[8] == np.inf and y[9] == 0.0  # just past the thresholds: what correct rounding gives
    # the largest finite result is finite, the smallest nonzero one nonzero
    assert np.isfinite(call(np.array([kp.xmax], dt))[0]) and call(np.array([kp.xmin], dt))[0] > 0


def test_thresholds_and_constants():
    """The thresholds are the last points before exp(x) rounds to inf / to 0; the table and the
    Cody-Waite split are what the derivation assumes."""
    for prec, kp in KERNEL.items():
        dt = DT[prec]
        fi = np.finfo(dt)
        with mp.workdps(40):
            inf_at = mp.mpf(float(fi.max)) * (1 + mp.mpf(2) ** -(fi.nmant + 1))
            half_min = mp.mpf(float(fi.smallest_subnormal)) / 2
            up = float(np.nextafter(dt(kp.xmax), dt(np.inf)))
            down = float(np.nextafter(dt(kp.xmin), dt(-np.inf)))
            assert mp.exp(kp.xmax) < inf_at <= mp.exp(up)
            assert mp.exp(down) < half_min < mp.exp(kp.xmin)
            c = exp_bound.constants(prec)
            hi_bits = len(bin(int(mp.mpf(c["LN2_32_HI"]) * 2 ** 80)).rstrip("0")) - 2
            assert hi_bits <= kp.hi_bits and terms(prec)["k_max"] * 2 ** kp.hi_bits < 2 ** kp.p
            for j, t in enumerate(exp_bound.table(prec)):
                assert dt(t) == t
                assert abs(mp.mpf(t) - mp.mpf(2) ** (mp.mpf(j) / 32)) <= mp.mpf(float(np.spacing(dt(t)))) / 2
