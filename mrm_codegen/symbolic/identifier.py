"""The NN identifier with RISE feedback, equations (33)-(42)."""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from mrm_codegen.symbolic.compliance import sgn

Expr = sp.Expr


def identifier_error(x_iv: Expr, xhat_iv: Expr) -> Expr:
    """(37) e_iv = x_iv − x̂_iv."""
    return x_iv - xhat_iv


def rise_feedback(e_iv: Expr, xi_lin: Expr, xi_sgn: Expr, alpha_iv: Expr) -> Expr:
    """(37) δ_iv = α_iv e_iv + Ξ_iv, with Ξ_iv = Ξ_lin + Ξ_sgn split as in (38)."""
    return alpha_iv * e_iv + xi_lin + xi_sgn


def rise_integral_rates(e_iv: Expr, alpha_iv: Expr, beta_iv: Expr, gamma_iv: Expr, eta_iv1: Expr) -> tuple[Expr, Expr]:
    """(38) Ξ̇_iv = (α_iv β_iv + γ_iv) e_iv + η_iv1 sgn(e_iv), returned as (linear part, sgn part).

    The two parts are integrated separately so that (71), which drops the sgn integral from u_i2
    (E4), can be reproduced without changing the identifier.
    """
    return (alpha_iv * beta_iv + gamma_iv) * e_iv, eta_iv1 * sgn(e_iv)


def nn_output(w: Sequence[Expr], sigma: Sequence[Expr]) -> Expr:
    """ŵᵀσ, the NN part of (36) and of ν̂_i = ŵ_ivᵀσ_iv + δ_iv (39)."""
    return sum((wi * si for wi, si in zip(w, sigma, strict=True)), sp.Integer(0))


def lumped_uncertainty_estimate(nn: Expr, delta_iv: Expr) -> Expr:
    """(39) ν̂_i = ŵ_ivᵀσ_iv + δ_iv: the estimate of ν_i + p_i (A1)."""
    return nn + delta_iv


def identifier_rate(nn: Expr, u_iv: Expr, delta_iv: Expr) -> Expr:
    """(36) x̂̇_iv = ŵ_ivᵀσ_iv + u_iv + δ_iv."""
    return nn + u_iv + delta_iv


def identifier_input(phi: Expr, B: Expr, u: Expr, state: str, edot: Expr, alpha_e: Expr, qdd_d: Expr) -> Expr:
    """(35) the known input u_iv of the identified system ẋ_iv = ν_i + p_i + u_iv (A1).

    ``velocity``: x_iv := x_i2, u_iv = φ_i + B_i u_i (u_i the applied, saturated torque);
    ``filtered_error``: x_iv := l_i, u_iv = φ_i + α_ie ė_i − ẍ_id + B_i u_i (from (25)).
    """
    if state == "velocity":
        return phi + B * u
    if state == "filtered_error":
        return phi + alpha_e * edot - qdd_d + B * u
    raise ValueError(state)


def identifier_weight_rate(P_v: Expr, sigma_prime: Sequence[Expr], xhat_dot: Expr, e_iv: Expr) -> list[Expr]:
    """(42) ŵ̇_iv = P_iv σ'_iv x̂̇_iv e_iv (before projection), P_iv = P_v I (A4)."""
    return [P_v * sp_ * xhat_dot * e_iv for sp_ in sigma_prime]


def ball_projection(w: Sequence[Expr], radius: Expr) -> list[Expr]:
    """(42) proj(·), A6 discrete form: radial clipping of the Euler step onto ‖ŵ‖ ≤ W̄.

    The factor W̄/max(‖w‖, W̄) is ≤ 1 and never divides by zero (W̄ > 0).
    """
    norm = sp.sqrt(sum((wi**2 for wi in w), sp.Integer(0)))
    scale = radius / sp.Max(norm, radius)
    return [wi * scale for wi in w]
