"""The generated tan kernel (``generate --math kernels``) against its proven bound (docs/accuracy.md).

Reference, as for the exp kernel (tests/backends/test_exp_kernel.py): the bulk (>= 10^6 points per precision) is
NumPy's ``tan`` in x86-64 long double (64-bit significand; glibc ``tanl`` within a few ulp of it, 2^-60 relative
taken as its error and added to the tolerance, 2^-7 u of double), a subset and every edge against mpmath at
40 digits, which also checks the long-double reference. The kernel is compiled into a shared library and
called on NumPy arrays through ctypes.
"""

from __future__ import annotations

import ctypes

import mpmath as mp
import numpy as np
import pytest

from mrm_codegen.backends import tan_bound, toolchain
from mrm_codegen.backends.c import tan_kernel
from mrm_codegen.backends.tan_bound import KERNEL, bound_u, constants, domain, terms

DT = {"double": np.float64, "single": np.float32}
N_BULK = 1_000_000
#: the long-double reference's own relative error (glibc tanl: a few ulp of a 64-bit significand)
REF_REL = 2.0 ** -60
#: (13)'s clamp of the tan argument (E9): the largest |argument| the step can pass
CLAMP = 1.5706742564823966

pytestmark = [pytest.mark.compile,
              pytest.mark.skipif(np.finfo(np.longdouble).nmant < 63,
                                reason="the bulk reference needs an x87 80-bit long double")]


@pytest.fixture(scope="module", params=["double", "single"])
def kernel(request):
    prec = request.param
    ct = "double" if prec == "double" else "float"
    src = "\n".join(["#include <math.h>", *tan_kernel.kernel_source(prec, "t_"),
                     f"void t_tan_array(const {ct}* x, {ct}* y, long n)",
                     "{", "    for (long i = 0; i < n; ++i) {", "        y[i] = t_kernel_tan(x[i]);", "    }", "}",
                     f"void t_libm_array(const {ct}* x, {ct}* y, long n)",
                     "{", "    for (long i = 0; i < n; ++i) {",
                     f"        y[i] = tan{'' if prec == 'double' else 'f'}(x[i]);", "    }", "}", ""])
    lib = ctypes.CDLL(str(toolchain.compile_shared({"ktan.c": src}, f"ktan_{prec}")))
    ptr = np.ctypeslib.ndpointer(DT[prec], flags="C_CONTIGUOUS")

    def wrap(f):
        f.argtypes = [ptr, ptr, ctypes.c_long]

        def call(x):
            x = np.ascontiguousarray(x, dtype=DT[prec])
            y = np.empty_like(x)
            f(x, y, x.size)
            return y
        return call
    return prec, wrap(lib.t_tan_array), wrap(lib.t_libm_array)


def _ulps_around(v: float, dt, n: int, rng) -> np.ndarray:
    """``n`` points within 2^12 ulp (float: 2^6) of ``v``, both sides."""
    base = np.full(n, v, dtype=dt)
    w = 4096 if dt == np.float64 else 64
    return (base + rng.integers(-w, w + 1, n).astype(dt) * np.spacing(base)).astype(dt)


def _points(prec: str, n: int) -> np.ndarray:
    """Uniform over the proven domain, log-uniform near 0 (both signs), around the branch point fl(pi/4), just
    below fl(pi/2) (the cot branch's smallest r) and around (13)'s clamp."""
    dt, top = DT[prec], domain(prec)
    rng = np.random.default_rng(15)
    a = rng.uniform(-top, top, n // 2)
    b = np.exp(rng.uniform(np.log(1e-30), np.log(top), n // 4)) * rng.choice([-1.0, 1.0], n // 4)
    m = n - n // 2 - n // 4
    c = _ulps_around(constants(prec)["PIO4"], dt, m // 3, rng)
    k = rng.integers(0, 1 << (16 if dt == np.float64 else 8), m // 3).astype(dt)
    d = (dt(top) - k * np.spacing(dt(top))).astype(dt)
    e = _ulps_around(CLAMP, dt, m - 2 * (m // 3), rng)
    x = np.concatenate([a, b, c, d, e]).astype(dt)
    return x[np.abs(x) <= top]


def _edges(prec: str) -> np.ndarray:
    dt = DT[prec]
    fi = np.finfo(dt)
    c = constants(prec)
    xs = [0.0, fi.tiny, fi.smallest_subnormal, fi.eps, c["TINY"], c["PIO4"], c["P1"], CLAMP, 1.0, 0.5, 1e-5, 0.1]
    base = np.array(xs, dtype=dt)
    near = [np.nextafter(base, dt(np.inf)), np.nextafter(base, dt(-np.inf))]
    x = np.concatenate([base, *near, -base, *(-v for v in near)]).astype(dt)
    return x[np.abs(x) <= domain(prec)]


def _check(prec: str, x: np.ndarray, y: np.ndarray, ref: np.ndarray) -> float:
    """Assert the bound pointwise (no absolute part: every result is normal or an exact zero); returns the
    largest relative error in units of u."""
    u = np.longdouble(2.0 ** -KERNEL[prec].p)
    err = np.abs(y.astype(np.longdouble) - ref)
    tol = (np.longdouble(bound_u(prec)) * u + np.longdouble(REF_REL)) * np.abs(ref)
    bad = err > tol
    assert not bad.any(), f"{prec}: x = {x[bad][:5]!r}: tan = {y[bad][:5]!r}, reference {ref[bad][:5]!r}"
    nz = ref != 0
    return float(np.max(err[nz] / np.abs(ref[nz])) / u)


def test_bulk_within_the_proven_bound(kernel):
    prec, call, _ = kernel
    x = _points(prec, N_BULK)
    assert x.size > 0.99 * N_BULK
    measured = _check(prec, x, call(x), np.tan(x.astype(np.longdouble)))
    assert measured <= bound_u(prec)
    assert measured > 0.4  # the check can see an error: the kernel is not exact (and the test not vacuous)


def test_edges_and_subset_against_mpmath(kernel):
    prec, call, _ = kernel
    x = np.concatenate([_edges(prec), _points(prec, 3000)])
    y = call(x)
    with mp.workdps(40):
        ref = [mp.tan(mp.mpf(float(v))) for v in x]
        ref_ld = np.array([np.longdouble(mp.nstr(v, 25)) for v in ref])
        ld = np.tan(x.astype(np.longdouble))
        assert np.all(np.abs(ld - ref_ld) <= np.longdouble(REF_REL) * np.abs(ref_ld))
    _check(prec, x, y, ref_ld)
    # odd, -0 kept; float's fl(pi/2) lies above pi/2, where tan is negative
    assert np.array_equal(np.signbit(y), np.signbit(x) ^ (np.abs(x.astype(np.float64)) > np.pi / 2))


def test_outside_the_domain_is_libm(kernel):
    """NaN, +-inf and |x| > fl(pi/2) give exactly what libm's tan gives (the kernel's wide path)."""
    prec, call, libm = kernel
    dt = DT[prec]
    fi = np.finfo(dt)
    top = dt(domain(prec))
    rng = np.random.default_rng(3)
    x = np.concatenate([np.array([np.nan, np.inf, -np.inf, fi.max, -fi.max, np.nextafter(top, dt(np.inf)),
                                  -np.nextafter(top, dt(np.inf)), 3.0, 1e6, -1e30], dt),
                        rng.uniform(-1e4, 1e4, 10_000).astype(dt)])
    x = x[~(np.abs(x) <= top)]
    y, ref = call(x), libm(x)
    assert np.array_equal(np.isnan(y), np.isnan(ref))
    assert np.array_equal(y[~np.isnan(y)], ref[~np.isnan(ref)])
    assert np.isnan(y[:3]).all()


def test_constants_and_terms():
    """The parts of pi/2 and the branch point are what the derivation assumes; the truncation is below 0.05 u
    and the bound below libm's allowance (8 u), so the kernel never widens a budget."""
    for prec in KERNEL:
        dt = DT[prec]
        c = constants(prec)
        with mp.workdps(60):
            for k in ("P1", "P2", "P3", "PIO4"):
                assert float(dt(c[k])) == c[k]
            assert abs(mp.mpf(c["P1"]) - mp.pi / 2) <= mp.mpf(float(np.spacing(dt(c["P1"])))) / 2
            assert c["PIO4"] == c["P1"] / 2
            # Fast2Sum on the cot branch: every nonzero a - P1 outweighs P2
            assert float(np.spacing(dt(c["PIO4"]))) > abs(c["P2"])
            # the three parts' error, against the smallest r of the cot branch: far below u
            eps = abs(mp.pi / 2 - mp.mpf(c["P1"]) - mp.mpf(c["P2"]) - mp.mpf(c["P3"]))
            assert eps / terms(prec)["r_min"] < mp.mpf(2) ** -(KERNEL[prec].p + 20)
        t = terms(prec)
        assert t["truncation_u"] < 0.05 and bound_u(prec) < 8.0
        assert CLAMP < tan_bound.domain(prec)
