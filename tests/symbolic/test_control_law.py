"""Model compensation (32) against the design model (21)/(22), and the IDC term (17)."""

from __future__ import annotations

import sympy as sp

from mrm_codegen.symbolic import control_law as L
from mrm_codegen.symbolic import joint_model as M

x2, tauF, qdd, edot, eps = sp.symbols("x2 tau_F qdd_d edot eps", real=True)
fb, fc, fs, ftau, Im, g, ae = sp.symbols("fb fc fs ftau I_m gear alpha_e", positive=True)


def test_32_cancels_22_for_any_state():
    """E1/E2: B_i u_i1 + φ_i + α_ie ė_i − ẍ_id = 0 identically (exact symbolic check), exact and smoothed sgn."""
    for smoothing in (None, eps):
        F = M.nominal_friction(x2, fb, fc, fs, ftau, smoothing)
        B = M.input_gain(Im, g)
        u1 = L.model_compensation(F, tauF, g, B, qdd, edot, ae)
        phi = M.known_dynamics(F, tauF, g, B)
        assert sp.simplify(sp.expand(B * u1 + phi + ae * edot - qdd)) == 0


def test_16_nominal_friction_is_the_printed_form():
    """(16)/(32) as printed (E1: the Stribeck exponent in q̇², not q): f̂_b q̇ + (f̂_s e^{−f̂_τ q̇²} + f̂_c) sgn q̇."""
    printed = fb * x2 + (fs * sp.exp(-ftau * x2**2) + fc) * sp.sign(x2)
    assert sp.simplify(M.nominal_friction(x2, fb, fc, fs, ftau) - printed) == 0
    assert sp.simplify(M.nominal_friction(x2, fb, fc, fs, ftau) - printed.subs(x2**2, x2)) != 0


def test_16_regressor_is_the_parameter_gradient():
    """(16) Y(q̇) = ∂F/∂[f_b, f_c, f_s, f_τ] of the nominal friction (the Taylor expansion behind YF̃)."""
    F = M.nominal_friction(x2, fb, fc, fs, ftau)
    Y = M.friction_regressor(x2, fs, ftau)
    for p, y in zip((fb, fc, fs, ftau), Y, strict=True):
        assert sp.simplify(sp.diff(F, p) - y) == 0


def test_17_idc_for_two_parallel_joints():
    """(17) with n = 2: h_1 = 0 and h_2 = I_2m (z_m2·z_l1) q̈_1, the double sum is empty."""
    qdd_ = sp.symbols("qdd1 qdd2", real=True)
    qd_ = sp.symbols("qd1 qd2", real=True)
    a = sp.Symbol("a", real=True)
    z_l = [[0, 1, 0], [0, 1, 0]]
    z_m = [[0, 1, 0], [sp.sin(a), sp.cos(a), 0]]
    assert M.interconnection_torque(0, Im, z_m, z_l, qdd_, qd_) == 0
    assert sp.simplify(M.interconnection_torque(1, Im, z_m, z_l, qdd_, qd_) - Im * sp.cos(a) * qdd_[0]) == 0


def test_17_idc_velocity_terms_for_three_joints():
    """(17) for i = 3 contains I_m z_m3ᵀ(z_l1 × z_l2) q̇_1 q̇_2 (E14: 1 ≤ k < j ≤ i−1)."""
    qdd_ = sp.symbols("qdd1:4", real=True)
    qd_ = sp.symbols("qd1:4", real=True)
    z_l = [[0, 0, 1], [0, 1, 0], [1, 0, 0]]
    z_m = [[0, 0, 1], [0, 1, 0], [1, 0, 0]]
    h3 = M.interconnection_torque(2, Im, z_m, z_l, qdd_, qd_)
    cross = sp.Matrix(z_l[0]).cross(sp.Matrix(z_l[1]))  # = (-1, 0, 0)
    expected = Im * (sp.Matrix(z_m[2]).dot(cross) * qd_[0] * qd_[1])  # z_m3 ⟂ z_l1, z_l2
    assert sp.simplify(h3 - expected) == 0 and expected != 0


def test_71_saturates_and_keeps_sign():
    """(71): |u| ≤ u_max and sat is the identity inside."""
    u1, u2, u3 = sp.symbols("u1 u2 u3", real=True)
    umax = sp.Symbol("u_max", positive=True)
    u = L.applied_torque(u1, u2, u3, umax)
    f = sp.lambdify([u1, u2, u3, umax], u)
    assert f(0.1, 0.2, -0.05, 1.0) == 0.1 + 0.2 - 0.05
    assert f(5.0, 0.0, 0.0, 1.0) == 1.0 and f(-5.0, 0.0, 0.0, 1.0) == -1.0
