"""The simulation's deterministic sin, cos, atan (double and float) and tanh kernels against mpmath.

The kernels are compiled exactly as the simulation compiles them (``math_kernels.deterministic_source``, the loop's
flags ``SIM_FLAGS`` with -ffp-contract=off) and called on NumPy arrays through ctypes. Reference: mpmath at 40 digits
(the exact value of the double argument), the error in ulp of the exact result's binade (2^(e - 52) for
|f(x)| in [2^e, 2^(e+1)), float 2^(e - 23)). Each kernel's asserted bound is the a-priori estimate of its module
(``ERROR_ULP``, derived in its docstring); the test also requires the measured maximum to exceed 0.3 ulp, so that
the comparison can see an error at all. The points cover the ranges the simulation calls them on (docs/simulation.md,
"Deterministic math") and the kernels' whole domain: uniform and log-uniform, every branch point and its neighbours,
the doubles nearest to multiples of pi/2 (the reduction's hardest cases), tiny and huge arguments.
"""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import mpmath as mp
import numpy as np
import pytest

from mrm_codegen.backends import toolchain
from mrm_codegen.backends.c import atan_kernel, math_kernels, sincos_kernel, tan_kernel, tanh_kernel
from mrm_codegen.backends.c.harness import SIM_FLAGS
from mrm_codegen.backends.exp_bound import FORMATS
from mrm_codegen.backends.tan_bound import domain

pytestmark = [pytest.mark.compile]

STRICT = ("-Wall", "-Wextra", "-Wpedantic", "-Werror")
#: kernel name -> (C type, IR function); d_ double, f_ float
KERNELS = {"d_kernel_sin": ("double", "sin"), "d_kernel_cos": ("double", "cos"), "d_kernel_atan": ("double", "atan"),
           "d_kernel_tanh": ("double", "tanh"), "d_kernel_tan": ("double", "tan"), "f_kernel_atan": ("float", "atan"),
           "f_kernel_tan": ("float", "tan")}
DT = {"double": np.float64, "float": np.float32}
MP = {"sin": mp.sin, "cos": mp.cos, "atan": mp.atan, "tanh": mp.tanh}
#: libm names that must not be imported by a build of the kernels (nor of the simulation, test_simulate_deterministic)
TRANSCENDENTAL = {f + s for f in ("exp", "sin", "cos", "sincos", "tan", "atan", "tanh", "log", "pow", "atan2",
                                  "expm1", "log1p") for s in ("", "f")}


def _source() -> str:
    calls = " ".join(f"{k}(" for k in KERNELS)  # what the kernels' selection scans for
    lines = ["#include <math.h>", "#include <string.h>",
             *math_kernels.deterministic_source("double", "d_", calls),
             *(ln for ln in math_kernels.deterministic_source("single", "f_", calls) if not ln.startswith("#include"))]
    for name, (ct, _) in KERNELS.items():
        lines += [f"void {name}_array(const {ct}* x, {ct}* y, long n);",
                  f"void {name}_array(const {ct}* x, {ct}* y, long n)",
                  "{", "    for (long i = 0; i < n; ++i) {", f"        y[i] = {name}(x[i]);", "    }", "}"]
    return "\n".join(lines) + "\n"


def _build(cc: str | None = None):
    return toolchain.compile_shared({"kdet.c": _source()}, f"kdet_{cc or 'cc'}", cc=cc, flags=(*SIM_FLAGS, *STRICT))


@pytest.fixture(scope="module")
def k():
    lib = ctypes.CDLL(str(_build()))

    def wrap(name: str):
        dt = DT[KERNELS[name][0]]
        f = getattr(lib, name + "_array")
        ptr = np.ctypeslib.ndpointer(dt, flags="C_CONTIGUOUS")
        f.argtypes = [ptr, ptr, ctypes.c_long]

        def call(x):
            x = np.ascontiguousarray(x, dtype=dt)
            y = np.empty_like(x)
            f(x, y, x.size)
            return y
        return call
    return {name: wrap(name) for name in KERNELS}


def max_ulp(fn: str, x: np.ndarray, y: np.ndarray, mant: int) -> tuple[float, float]:
    """(largest error in ulp of the exact result's binade, its argument) over the nonzero results."""
    worst, at = 0.0, 0.0
    with mp.workdps(40):
        for xv, yv in zip(x.tolist(), y.tolist(), strict=True):
            ref = MP[fn](mp.mpf(xv))
            if ref == 0:
                assert yv == 0
                continue
            _, e = mp.frexp(ref)  # |ref| = m 2^e, m in [1/2, 1)
            err = float(abs(mp.mpf(yv) - ref) / mp.ldexp(1, int(e) - 1 - mant))
            if err > worst:
                worst, at = err, xv
    return worst, at


def _around(values, dt, n_side: int) -> np.ndarray:
    """Each value and its ``n_side`` neighbours on either side (in ``dt``)."""
    out = []
    for v in np.asarray(values, dtype=dt):
        lo = hi = v
        out.append(v)
        for _ in range(n_side):
            lo, hi = np.nextafter(lo, dt(-np.inf)), np.nextafter(hi, dt(np.inf))
            out += [lo, hi]
    return np.array(out, dtype=dt)


def _signed(rng, a: np.ndarray) -> np.ndarray:
    return a * rng.choice([-1.0, 1.0], a.size)


def _sincos_points() -> np.ndarray:
    rng = np.random.default_rng(20)
    top = 2.0 ** sincos_kernel.XMAX_LOG2
    n_max = int(top * 2 / np.pi)
    ks = np.concatenate([np.arange(1, 65), rng.integers(1, n_max, 2000)])
    with mp.workdps(40):  # the doubles nearest to k pi/2 (and their neighbours): r as small as the format allows
        near = _around([float(mp.mpf(int(k)) * mp.pi / 2) for k in ks], np.float64, 1)
    edges = _around([2.0 ** sincos_kernel.TINY_LOG2, np.pi / 4, 3 * np.pi / 4, 1.0, top], np.float64, 2)
    x = np.concatenate([rng.uniform(-2 * np.pi, 2 * np.pi, 12000),  # link angles, their sums
                        rng.uniform(-1e3, 1e3, 8000),  # 2 theta_m (the ripple), omega t
                        _signed(rng, np.exp(rng.uniform(np.log(1e-12), np.log(top), 8000))),
                        near, -near, edges, -edges])
    return x[np.abs(x) <= top]


def test_sin_cos_against_mpmath(k):
    x = _sincos_points()
    for fn in ("sin", "cos"):
        worst, at = max_ulp(fn, x, k[f"d_kernel_{fn}"](x), 52)
        assert 0.3 < worst <= sincos_kernel.ERROR_ULP, f"{fn}: {worst} ulp at x = {at!r}"


def _atan_points(dt) -> np.ndarray:
    rng = np.random.default_rng(21)
    tiny, huge = atan_kernel.LIMITS["double" if dt == np.float64 else "single"]
    breaks = [7 / 16, 11 / 16, 19 / 16, 39 / 16, 0.5, 1.0, 1.5, 2.0 ** tiny, 2.0 ** huge]
    x = np.concatenate([rng.uniform(-3, 3, 12000), rng.uniform(-100, 100, 4000),
                        _signed(rng, np.exp(rng.uniform(np.log(1e-30), np.log(1e30), 12000)))]).astype(dt)
    e = _around(breaks, dt, 3)
    return np.concatenate([x, e, -e])


@pytest.mark.parametrize("prec", ["double", "single"])
def test_atan_against_mpmath(k, prec):
    dt = np.float64 if prec == "double" else np.float32
    x = _atan_points(dt)
    worst, at = max_ulp("atan", x, k[("d" if prec == "double" else "f") + "_kernel_atan"](x), FORMATS[prec].mant)
    assert 0.3 < worst <= atan_kernel.ERROR_ULP, f"{prec}: {worst} ulp at x = {at!r}"


def test_tanh_against_mpmath(k):
    rng = np.random.default_rng(22)
    e = _around([tanh_kernel.SMALL, tanh_kernel.BIG, 2.0 ** tanh_kernel.TINY_LOG2, 19.06, 1.0], np.float64, 3)
    x = np.concatenate([rng.uniform(-1.5, 1.5, 12000),  # v/v_s near the smoothing's knee
                        _signed(rng, np.exp(rng.uniform(np.log(1e-30), np.log(30.0), 12000))),
                        rng.uniform(tanh_kernel.SMALL, 1.0, 4000), e, -e])
    worst, at = max_ulp("tanh", x, k["d_kernel_tanh"](x), 52)
    assert 0.3 < worst <= tanh_kernel.ERROR_ULP, f"tanh: {worst} ulp at x = {at!r}"


def test_special_values_and_symmetry(k):
    """NaN in, NaN out; the limits at +-inf; sin/cos NaN beyond 2^20 (their defined fallback); -0 kept by the odd
    functions; odd and even bit for bit (the kernels work on |x| and copy the sign)."""
    nan, inf = np.nan, np.inf
    top = 2.0 ** sincos_kernel.XMAX_LOG2
    for fn in ("sin", "cos"):
        y = k[f"d_kernel_{fn}"](np.array([nan, inf, -inf, np.nextafter(top, inf), -np.nextafter(top, inf), 1e300]))
        assert np.isnan(y).all()
    assert k["d_kernel_cos"](np.array([0.0, -0.0])).tolist() == [1.0, 1.0]
    for name in ("d_kernel_sin", "d_kernel_atan", "d_kernel_tanh", "f_kernel_atan"):
        dt = DT[KERNELS[name][0]]
        y = k[name](np.array([0.0, -0.0, nan], dtype=dt))
        assert y[0] == 0 and not np.signbit(y[0]) and y[1] == 0 and np.signbit(y[1]) and np.isnan(y[2])
    for name in ("d_kernel_atan", "f_kernel_atan"):
        dt = DT[KERNELS[name][0]]
        y = k[name](np.array([inf, -inf], dtype=dt))
        assert y.tolist() == [float(dt(np.pi / 2)), -float(dt(np.pi / 2))]
    assert k["d_kernel_tanh"](np.array([inf, -inf, 30.0, -30.0])).tolist() == [1.0, -1.0, 1.0, -1.0]
    rng = np.random.default_rng(23)
    x = _signed(rng, np.exp(rng.uniform(np.log(1e-10), np.log(1e5), 20000)))
    for name in ("d_kernel_sin", "d_kernel_atan", "d_kernel_tanh", "f_kernel_atan"):
        xs = x.astype(DT[KERNELS[name][0]])
        assert np.array_equal(k[name](-xs), -k[name](xs)), name
    assert np.array_equal(k["d_kernel_cos"](-x), k["d_kernel_cos"](x))


def test_tan_without_libm_is_the_tan_kernel(k):
    """The simulation's tan (wide path NaN instead of libm's tan) is the proven kernel inside fl(pi/2) bit for bit
    (the same C but for that line) and NaN outside it."""
    for prec, name in (("double", "d_kernel_tan"), ("single", "f_kernel_tan")):
        libm = "\n".join(tan_kernel.kernel_source(prec, "t_"))
        nan = "\n".join(tan_kernel.kernel_source(prec, "t_", wide="nan"))
        assert [a for a, b in zip(libm.split("\n"), nan.split("\n"), strict=True) if a != b] == \
            [ln for ln in libm.split("\n") if "libm's tan" in ln or "return tan" in ln]
        dt = np.float64 if prec == "double" else np.float32
        top = dt(domain(prec))
        y = k[name](np.array([np.nan, np.inf, -np.inf, np.nextafter(top, dt(np.inf)), dt(3.0)], dtype=dt))
        assert np.isnan(y).all()


def test_constants():
    """The parts of pi/2: P1..P3 of 33 bits (so n P_i is exact for |n| < 2^20, and 2^20 2/pi + 1/2 < 2^20), their sum
    within 2^-150 of pi/2; the Taylor polynomials' truncation criterion (alternating, decreasing series)."""
    c = sincos_kernel.constants()
    for i in (1, 2, 3):
        m, e = np.frexp(c[f"P{i}"])
        assert float(np.ldexp(m, 33)) == round(np.ldexp(m, 33))  # 33 significant bits
    assert 2.0 ** sincos_kernel.XMAX_LOG2 * 2 / np.pi + 0.5 < 2.0 ** sincos_kernel.N_LOG2
    assert sincos_kernel.N_LOG2 + sincos_kernel.PART_BITS <= 53
    with mp.workdps(80):
        assert abs(sum(mp.mpf(c[f"P{i}"]) for i in range(1, 5)) - mp.pi / 2) < mp.mpf(2) ** -150
        assert abs(mp.mpf(c["INV_PIO2"]) - 2 / mp.pi) <= mp.mpf(2) ** -54
        # atan: the first omitted term at 7/16 below 0.05 u (relative to atan t >= t (1 - t^2/3))
        for prec in ("double", "single"):
            n = atan_kernel.degree_terms(prec)
            u = mp.mpf(2) ** -(FORMATS[prec].mant + 1)
            t = mp.mpf(7) / 16
            assert t ** (2 * n + 2) / (2 * n + 3) / (1 - t * t / 3) <= u / 20
            ct = atan_kernel.constants(prec)
            assert abs(mp.mpf(ct["A0_HI"]) + mp.mpf(ct["A0_LO"]) - mp.atan(mp.mpf("0.5"))) < u * u
        # tanh: coefficients are the series' (c_2 = -1/3, c_3 = 2/15), the first omitted term below 0.05 u
        tc = tanh_kernel.constants()
        assert tc["T1"] == -1 / 3 and tc["T2"] == 2 / 15 and tc["T3"] == float(mp.mpf(-17) / 315)
        n = tanh_kernel.degree_terms()
        assert abs(tanh_kernel._coefficient(n + 2)) * mp.mpf(tanh_kernel.SMALL) ** (2 * n + 2) / mp.mpf("0.9") \
            <= mp.mpf(2) ** -53 / 20
        assert mp.tanh(tanh_kernel.SMALL) > mp.mpf("0.9") * tanh_kernel.SMALL  # the 0.9 a used above


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_warning_free_and_libm_free(cc):
    """-Wall -Wextra -Wpedantic -Werror clean with gcc and clang; the built library imports no transcendental."""
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} not installed")
    so = _build(cc)
    nm = subprocess.run(["nm", "-D", "--undefined-only", str(so)], capture_output=True, text=True, check=True).stdout
    imported = {ln.split()[-1].split("@")[0] for ln in nm.splitlines() if ln.strip()}
    assert not imported & TRANSCENDENTAL, imported & TRANSCENDENTAL
