"""The control terms: filtered error (24), u_i1 (32), u_i2 (50), û_i3 (64), p̂_i (65), the law (71)."""

from __future__ import annotations

import sympy as sp

Expr = sp.Expr


def tracking_error(x: Expr, x_d: Expr) -> Expr:
    """(24) e_i = x_i1 − x_id (and ė_i = x_i2 − ẋ_id)."""
    return x - x_d


def filtered_error(e: Expr, edot: Expr, alpha_e: Expr) -> Expr:
    """(24) l_i = ė_i + α_ie e_i."""
    return edot + alpha_e * e


def model_compensation(F_hat: Expr, tau_F_hat: Expr, gear: Expr, B: Expr, qdd_d: Expr, edot: Expr,
                       alpha_e: Expr) -> Expr:
    """(32) u_i1 = F̂_i(x_i2) + τ̂_iF/γ_i + B_i⁻¹ẍ_id − B_i⁻¹α_ie ė_i.

    It makes B_i u_i1 + φ_i + α_ie ė_i − ẍ_id = 0 exactly with φ_i from (22) (E1).
    """
    return F_hat + tau_F_hat / gear + (qdd_d - alpha_e * edot) / B


def learning_compensation(nn: Expr, e_iv: Expr, xi_lin: Expr, xi_sgn: Expr, alpha_iv: Expr, B: Expr,
                          with_sgn: bool) -> Expr:
    """(50) u_i2 = −B_i⁻¹(ŵ_ivᵀσ_iv + α_iv e_iv + ∫[(α_iv β_iv + γ_iv)e_iv + η_iv1 sgn e_iv]).

    E4: (71) drops the sgn integral; ``with_sgn`` (``u2_sgn``) keeps it so that the same δ_iv is used in
    (36) and here (the controller identity I1 then holds exactly).
    """
    return -(nn + alpha_iv * e_iv + xi_lin + (xi_sgn if with_sgn else 0)) / B


def zero_sum_control(grad_J: Expr, R: Expr, B: Expr) -> Expr:
    """(64) û_i3 = −½R_i⁻¹B_i∇σ_ic(l_i)ᵀŵ_ic (E13: the optimal part only)."""
    return -B * grad_J / (2 * R)


def worst_case_disturbance(grad_J: Expr, gamma_p: Expr) -> Expr:
    """(65) p̂_i = ∇σ_ic(l_i)ᵀŵ_ic/(2γ_ip²)."""
    return grad_J / (2 * gamma_p**2)


def applied_torque(u1: Expr, u2: Expr, u3: Expr, u_max: Expr) -> Expr:
    """(71) u_i = u_i1 + u_i2 + û_i3 — the split (30) of u_i* — saturated at ±u_max (the saturated
    value feeds u_iv, A1)."""
    return sp.Min(sp.Max(u1 + u2 + u3, -u_max), u_max)


def forward_euler(x: Expr, xdot: Expr, T: Expr) -> Expr:
    """Discretisation of the controller ODEs (36), (38), (42), (57), (67), (68): x⁺ = x + T ẋ."""
    return x + T * xdot


def first_order_lowpass(y_prev: Expr, u: Expr, omega: Expr, T: Expr) -> Expr:
    """Velocity estimator (docs/plant.md §6) and l̇ filter (A9): backward-Euler first-order low-pass
    y⁺ = y + a(u − y), a = ωT/(1 + ωT), ω = 2π f_c. Unconditionally stable for any T > 0."""
    a = omega * T / (1 + omega * T)
    return y_prev + a * (u - y_prev)
