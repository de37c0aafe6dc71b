"""Joint subsystem model, equations (15)-(22): friction, IDC coupling, state-space form."""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from mrm_codegen.symbolic.compliance import sgn

Expr = sp.Expr


def input_gain(motor_inertia: Expr, gear: Expr) -> Expr:
    """(21) B_i = 1/(I_im γ_i)."""
    return 1 / (motor_inertia * gear)


def friction_sign(v: Expr, smoothing: Expr | None) -> Expr:
    """(12) sgn(v); A14: optionally tanh(v/ε_v) as a flagged deviation (``friction_sgn_smoothing``)."""
    return sgn(v) if smoothing is None else sp.tanh(v / smoothing)


def nominal_friction(v: Expr, fb: Expr, fc: Expr, fs: Expr, ftau: Expr, smoothing: Expr | None = None) -> Expr:
    """(16), nominal part: F̂_i(v) = f̂_ib v + (f̂_is exp(−f̂_iτ v²) + f̂_ic) sgn(v)."""
    return fb * v + (fs * sp.exp(-ftau * v**2) + fc) * friction_sign(v, smoothing)


def friction_regressor(v: Expr, fs: Expr, ftau: Expr) -> list[Expr]:
    """(16) Y(q̇) = [q̇, sgn q̇, exp(−f̂τ q̇²) sgn q̇, −f̂_is q̇² exp(−f̂τ q̇²) sgn q̇]: ∂F/∂[f_b, f_c, f_s, f_τ]."""
    s = sgn(v)
    ex = sp.exp(-ftau * v**2)
    return [v, s, ex * s, -fs * v**2 * ex * s]


def interconnection_torque(i: int, motor_inertia: Expr, z_motor: Sequence[Sequence[Expr]],
                           z_link: Sequence[Sequence[Expr]], qdd: Sequence[Expr], qd: Sequence[Expr]) -> Expr:
    """(17) IDC h_i = I_im Σ_{j<i} z_miᵀ z_lj q̈_j + I_im Σ_{j=2}^{i−1} Σ_{k<j} z_miᵀ(z_lk × z_lj) q̇_k q̇_j.

    Joints are indexed from 0 here; E14: the index ranges are 1 ≤ k < j ≤ i−1.
    """
    zm = sp.Matrix(z_motor[i])
    h = sp.Integer(0)
    for j in range(i):
        h += (zm.T * sp.Matrix(z_link[j]))[0] * qdd[j]
    for j in range(1, i):
        for k in range(j):
            h += (zm.T * sp.Matrix(z_link[k]).cross(sp.Matrix(z_link[j])))[0] * qd[k] * qd[j]
    return motor_inertia * h


def known_dynamics(F_hat: Expr, tau_F_hat: Expr, gear: Expr, B: Expr) -> Expr:
    """(22) φ_i = −B_i(F̂_i(x_i2) + τ̂_iF/γ_i).

    E1: the Stribeck exponent is −f̂_iτ x_i2² (printed −f̂_iτ q_i), as in (16), (32), (71).
    E2: every torque of (15) is scaled by B_i, including d_ie (used in ν_i, analysis only).
    """
    return -B * (F_hat + tau_F_hat / gear)


def motor_side_acceleration(tau: Expr, tau_F: Expr, friction: Expr, h: Expr, d: Expr, motor_inertia: Expr,
                            gear: Expr) -> Expr:
    """(15) I_im γ_i q̈_i + τ_iF/γ_i + f_ri + h_i + d_i = τ_i, solved for q̈_i."""
    return (tau - tau_F / gear - friction - h - d) / (motor_inertia * gear)
