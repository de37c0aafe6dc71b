"""The plant's "true" joint friction (16): the nominal law with the true parameters, smoothed, plus a
position-dependent ripple f_ip (docs/plant.md §3).

The controller keeps the exact sgn of (12); the plant smooths it as tanh(v/v_s) (a flagged modelling
choice, docs/plant.md §3), which keeps the right-hand side Lipschitz so that fixed-step RK4 converges at its
order. Friction acts on the motor side and is evaluated at the motor velocity in link units (ω_m/γ).
"""

from __future__ import annotations

import sympy as sp

from mrm_codegen.symbolic.joint_model import friction_sign, nominal_friction

Expr = sp.Expr


def position_dependent_friction(v: Expr, theta_motor: Expr, amplitude: Expr, v_s: Expr) -> Expr:
    """f_ip = a_p sin(2θ_m) sgn(v): a ripple twice per wave-generator revolution (docs/plant.md §3), |f_ip| ≤ a_p."""
    return amplitude * sp.sin(2 * theta_motor) * friction_sign(v, v_s)


def true_friction(v: Expr, theta_motor: Expr, fb: Expr, fc: Expr, fs: Expr, ftau: Expr, amplitude: Expr,
                  v_s: Expr) -> Expr:
    """f_ri of (15)/(16) in the plant: F(v; true f_b, f_c, f_s, f_τ) with tanh(v/v_s) for sgn, plus f_ip."""
    return nominal_friction(v, fb, fc, fs, ftau, v_s) + position_dependent_friction(v, theta_motor, amplitude, v_s)
