"""Harmonic-drive compliance and torque estimation, (6), (8), (9), (11), (12), (13)."""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples

from mrm_codegen.symbolic import compliance as C

tau, tw, delta = sp.symbols("tau tau_W delta", real=True)
cF, eF, cW, eW, g, tc = sp.symbols("c_F e_F10 c_W e_W10 gear tau_clamp", positive=True)

# the two compliance readings of Table 1 (E9) and the wave-generator reading (E10)
COMPLIANCE = st.sampled_from([(83.5, 1.33), (0.0835, 1.33e4)])
C_W = st.sampled_from([89e3, 0.089])


def _estimate_mp(d, tW, gear, c_F, e_F10, c_W, e_W10, clamp):
    expr = C.joint_torque_estimate(delta, tw, g, cF, eF, cW, eW, C.tan_clamp_limit(cF, tc))
    f = sp.lambdify([delta, tw, g, cF, eF, cW, eW, tc], expr, "mpmath")
    # all arguments as mpf: a float*float product inside the lambdified code would round to float64
    return f(*(mp.mpf(v) for v in (d, tW, gear, c_F, e_F10, c_W, e_W10, clamp)))


@ci_examples(60)
@given(COMPLIANCE, C_W, st.floats(-0.999, 0.999), st.floats(-1.0, 1.0))
def test_13_inverts_8_and_4_over_valid_range(comp, c_W, frac, tau_W):
    """(13) applied to the series torsion (4) of (8) and (11) returns τ_F for |τ_F| < τ_clamp (E5)."""
    c_F, e_F10 = comp
    gear, e_W10, clamp = 100.0, 8.3e3, 30.0
    with mp.workdps(40):
        tau_F = mp.mpf(frac) * clamp
        dq = sp.lambdify([tau, tw, g, cF, eF, cW, eW],
                         C.series_torsion(C.flexspline_torsion(tau, cF, eF), C.wave_generator_torsion(tw, cW, eW), g),
                         "mpmath")(*(mp.mpf(v) for v in (tau_F, tau_W, gear, c_F, e_F10, c_W, e_W10)))
        back = _estimate_mp(dq, mp.mpf(tau_W), gear, c_F, e_F10, c_W, e_W10, clamp)
        # 40-digit evaluation; tan∘atan has condition number ≲ c_F τ π/2 ≈ 4e3, far below 1e-30 headroom
        assert abs(back - tau_F) <= mp.mpf("1e-25") * (1 + abs(tau_F))


@ci_examples(40)
@given(COMPLIANCE, st.floats(1.0, 1e6))
def test_13_saturates_beyond_clamp(comp, k):
    """E9: far beyond the valid torsion range the estimate stays at ±τ_clamp, never flips sign."""
    c_F, e_F10 = comp
    limit = math.pi / (2 * c_F * e_F10)
    for sign in (1, -1):
        with mp.workdps(30):
            est = _estimate_mp(mp.mpf(sign * limit * (1 + k)), 0, 100.0, c_F, e_F10, 89e3, 8.3e3, 30.0)
            assert abs(est - sign * 30.0) <= mp.mpf("1e-20")


def test_6_is_the_derivative_of_the_inverse_of_8():
    """(6) = dτ_F/dΔq_F: the reciprocal of d(8)/dτ, by differentiation of the source (inverse function thm)."""
    dqdtau = sp.diff(C.flexspline_torsion(tau, cF, eF), tau)
    assert sp.simplify(1 / dqdtau - C.flexspline_stiffness(tau, cF, eF)) == 0


@ci_examples(40)
@given(COMPLIANCE, st.floats(-0.95, 0.95))
def test_13_slope_equals_stiffness_6(comp, frac):
    """d(13)/dΔq at Δq = (8)(τ), τ_W = 0, equals the stiffness (6) at τ: (13) is the inverse of (8)."""
    c_F, e_F10 = comp
    clamp = 30.0
    expr = C.joint_torque_estimate(delta, 0, g, cF, eF, cW, eW, C.tan_clamp_limit(cF, tc))
    # inside the clamp Min/Max are the identity; differentiate the unclamped branch symbolically
    inner = expr.replace(sp.Min, lambda *a: a[-1] if a[-1].has(delta) else a[0])
    inner = inner.replace(sp.Max, lambda *a: a[-1] if a[-1].has(delta) else a[0])
    slope = sp.diff(inner, delta)
    assert inner.has(delta) and not inner.has(sp.Min) and not inner.has(sp.Max)
    with mp.workdps(30):
        t = mp.mpf(frac) * clamp
        d = sp.lambdify([tau, cF, eF], C.flexspline_torsion(tau, cF, eF), "mpmath")(t, mp.mpf(c_F), mp.mpf(e_F10))
        s = sp.lambdify([delta, g, cF, eF, cW, eW], slope, "mpmath")(
            d, *(mp.mpf(v) for v in (100.0, c_F, e_F10, 89e3, 8.3e3)))
        k = sp.lambdify([tau, cF, eF], C.flexspline_stiffness(tau, cF, eF), "mpmath")(t, mp.mpf(c_F), mp.mpf(e_F10))
        assert abs(s - k) <= mp.mpf("1e-20") * k


def test_11_is_the_integral_of_1_over_9():
    """(11)' = 1/(9) for τ_W ≠ 0 (E6: (9) in τ_W), and (11)(0) = 0."""
    for t in (sp.Symbol("t", positive=True), sp.Symbol("t", negative=True)):
        d = sp.diff(C.wave_generator_torsion(t, cW, eW), t)
        assert sp.simplify(d - 1 / C.wave_generator_stiffness(t, cW, eW)) == 0
    assert C.wave_generator_torsion(sp.Integer(0), cW, eW) == 0


@given(st.floats(-1e6, 1e6), C_W, st.floats(1.0, 1e5))
def test_11_is_bounded(tau_W, c_W, e_W10):
    """|(11)| < 1/(c_W e_W10) (the wave-generator torsion saturates, E8).

    Strictness is checkable at 30 digits only while exp(−c_W|τ_W|) > 1e-28, i.e. c_W|τ_W| < 64;
    beyond that 1 − exp(−x) rounds to 1 and only ≤ is decidable."""
    f = sp.lambdify([tw, cW, eW], C.wave_generator_torsion(tw, cW, eW), "mpmath")
    with mp.workdps(30):
        value = abs(f(mp.mpf(tau_W), mp.mpf(c_W), mp.mpf(e_W10)))
        bound = 1 / (mp.mpf(c_W) * e_W10)
        assert value <= bound
        if c_W * abs(tau_W) < 64:
            assert value < bound


def test_12_sgn_of_zero_is_zero():
    """(12) sgn(0) = 0 symbolically and in the NumPy evaluation path."""
    assert C.sgn(sp.Integer(0)) == 0
    x = sp.Symbol("x", real=True)
    f = sp.lambdify([x], C.sgn(x), "numpy")
    assert f(0.0) == 0.0 and f(-0.0) == 0.0 and f(1e-300) == 1.0 and f(-1e-300) == -1.0
    assert np.all(f(np.array([0.0, 2.0, -3.0])) == np.array([0.0, 1.0, -1.0]))


def test_torsion_sign_switch_E7():
    """E7: the sign-corrected torsion is the negative of (2) as printed."""
    qL, th = sp.symbols("q_L theta_M", real=True)
    a = C.total_torsion(qL, th, g, "motor_minus_link")
    b = C.total_torsion(qL, th, g, "link_minus_motor")
    assert sp.simplify(a + b) == 0 and sp.simplify(b - (qL - th / g)) == 0


def test_13_tan_cap_is_consistent_with_the_loader_limit():
    """E9: for every valid spec (c_F τ_clamp ≤ TAN_PRODUCT_MAX) the cap is inactive, and the cap itself is
    a float32 number below π/2 with a positive float32 tan (atanf of a huge product is not)."""
    from mrm_codegen.spec.relations import TAN_PRODUCT_MAX

    cap = float(C.TAN_ARG_MAX)
    assert math.atan(TAN_PRODUCT_MAX) < cap < math.pi / 2
    cap32 = np.float32(cap)
    assert float(cap32) < math.pi / 2 and np.tan(cap32) > 0
    assert float(np.float32(math.pi / 2)) > math.pi / 2  # why the cap is needed: fl32(π/2) is above π/2
