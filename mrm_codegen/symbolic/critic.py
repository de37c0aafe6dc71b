"""Critic and actors of the zero-sum game, equations (51)-(70)."""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from mrm_codegen.symbolic.identifier import nn_output

Expr = sp.Expr


def value_estimate(w_c: Sequence[Expr], sigma_c: Sequence[Expr]) -> Expr:
    """(55) Ĵ_i = ŵ_icᵀσ_ic(l_i) (logged only; the laws use the gradient)."""
    return nn_output(w_c, sigma_c)


def value_gradient(w_c: Sequence[Expr], grad_sigma_c: Sequence[Expr]) -> Expr:
    """(52)/(64) ∇σ_ic(l_i)ᵀŵ_ic = dĴ/dl: a scalar (A8)."""
    return nn_output(w_c, grad_sigma_c)


def utility(l: Expr, u: Expr, p: Expr, Q: Expr, R: Expr, gamma_p: Expr) -> Expr:
    """(26) U_i = Q_i l_i² + R_i u² − γ_ip² p² (which u and p: A10, A11)."""
    return Q * l**2 + R * u**2 - gamma_p**2 * p**2


def critic_regressor(grad_sigma_c: Sequence[Expr], ldot: Expr) -> list[Expr]:
    """(57) p_ic = ∇σ_ic(l_i) l̇_i (l̇ source: A9)."""
    return [g * ldot for g in grad_sigma_c]


def critic_weight_rate(psi: Sequence[Expr], w_c: Sequence[Expr], U: Expr, alpha_c: Expr) -> list[Expr]:
    """(57) ŵ̇_ic = −α_ic ψ(ψᵀŵ_ic + U_i)/(ψᵀψ + 1)²; ψᵀŵ + U is the Bellman residual Ĥ (56)."""
    residual = nn_output(psi, w_c) + U
    m = nn_output(psi, psi) + 1
    return [-alpha_c * p * residual / m**2 for p in psi]


def actor_u_error(w_a: Sequence[Expr], sigma_a: Sequence[Expr], u3_critic: Expr) -> Expr:
    """(66) e_ia = ŵ_iaᵀσ_ia + ½R_i⁻¹B_i∇σ_icᵀŵ_ic = ŵ_iaᵀσ_ia − û_i3 (û_i3 from (64))."""
    return nn_output(w_a, sigma_a) - u3_critic


def actor_p_error(w_p: Sequence[Expr], sigma_p: Sequence[Expr], p_critic: Expr) -> Expr:
    """(66) e_ip = ŵ_ipᵀσ_ip − ∇σ_icᵀŵ_ic/(2γ_ip²) = ŵ_ipᵀσ_ip − p̂_i (p̂_i from (65))."""
    return nn_output(w_p, sigma_p) - p_critic


def actor_weight_rate(sigma: Sequence[Expr], error: Expr, alpha: Expr) -> list[Expr]:
    """(67) ŵ̇_ia = −α_ia σ_ia e_ia and (68) ŵ̇_ip = −α_ip σ_ip e_ip (same form)."""
    return [-alpha * s * error for s in sigma]
