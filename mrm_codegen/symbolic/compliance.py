"""Harmonic-drive compliance and joint-torque estimation, equations (1)-(14).

Pure functions of SymPy expressions; each implements exactly one equation of the paper, with the
errata of ``docs/decisions.md`` applied where they are cited.
"""

from __future__ import annotations

import sympy as sp

Expr = sp.Expr


def sgn(x: Expr) -> Expr:
    """(12): sgn with sgn(0) = 0 (SymPy's ``sign`` has exactly this convention)."""
    return sp.sign(x)


def total_torsion(q_link: Expr, theta_motor: Expr, gear: Expr, torsion_sign: str) -> Expr:
    """(2) the total torsion measured by the two encoders.

    E7: (2) as printed is Δq_i = q_L − θ_M/γ; with (8)/(13) that gives τ_F the opposite sign from the
    one (15) needs when the motor drives the link, so the default is δ_i = θ_M/γ − q_L
    (``torsion_sign = "motor_minus_link"``); ``"link_minus_motor"`` reproduces (2) literally.
    """
    if torsion_sign == "motor_minus_link":
        return theta_motor / gear - q_link
    if torsion_sign == "link_minus_motor":
        return q_link - theta_motor / gear
    raise ValueError(torsion_sign)


def series_torsion(dq_F: Expr, dq_W: Expr, gear: Expr) -> Expr:
    """(4) Δq_i = Δq_iF + Δq_iW/γ_i: the flexspline and wave-generator torsions of (1) in series."""
    return dq_F + dq_W / gear


def flexspline_stiffness(tau_F: Expr, c_F: Expr, e_F10: Expr) -> Expr:
    """(6) local flexspline stiffness e_iFl = e_iF10 (1 + (c_iF τ_iF)²)."""
    return e_F10 * (1 + (c_F * tau_F) ** 2)


def flexspline_torsion(tau_F: Expr, c_F: Expr, e_F10: Expr) -> Expr:
    """(8) Δq_iF = arctan(c_iF τ_iF)/(c_iF e_iF10): the integral (7) of 1/(6)."""
    return sp.atan(c_F * tau_F) / (c_F * e_F10)


def wave_generator_stiffness(tau_W: Expr, c_W: Expr, e_W10: Expr) -> Expr:
    """(9) e_iWl = e_iW10 exp(c_iW |τ_iW|); E6: the argument is τ_iW (printed τ_iF)."""
    return e_W10 * sp.exp(c_W * sp.Abs(tau_W))


def wave_generator_torsion(tau_W: Expr, c_W: Expr, e_W10: Expr) -> Expr:
    """(11) Δq_iW = sgn(τ_iW)(1 − exp(−c_iW|τ_iW|))/(c_iW e_iW10): the integral (10) of 1/(9)."""
    return sgn(tau_W) * (1 - sp.exp(-c_W * sp.Abs(tau_W))) / (c_W * e_W10)


def wave_generator_torque(tau_motor: Expr) -> Expr:
    """(14) τ_iW = τ_im − I_im q̈_iW ≈ τ_im: the motor torque from the current."""
    return tau_motor


#: Largest tan argument of (13): π/2 − 2⁻¹³ (tan ≈ 8192). Far enough below π/2 that float32 cannot
#: round it past π/2 (where tan changes sign); the loader requires c_F τ_clamp ≤ 8000
#: (``spec.relations.TAN_PRODUCT_MAX``), so for a valid spec the limit below is arctan(c_F τ_clamp) and
#: this cap only guards run-time parameter edits.
TAN_ARG_MAX = (sp.pi / 2 - sp.Rational(1, 8192)).evalf(17)  # one literal in the generated code


def tan_clamp_limit(c_F: Expr, tau_clamp: Expr) -> Expr:
    """E9: the tan argument of (13) is clamped at ±(π/2 − ε), ε = arctan(1/(c_F τ_clamp)).

    π/2 − arctan(1/x) = arctan(x) for x > 0, so the limit is arctan(c_F τ_clamp) and the estimate
    is bounded by |τ̂_F| ≤ τ_clamp exactly, whatever the encoders report. The limit is capped at
    :data:`TAN_ARG_MAX` (atanf of a huge product rounds up to fl(π/2) > π/2 in float32).
    """
    return sp.Min(sp.atan(c_F * tau_clamp), TAN_ARG_MAX)


def joint_torque_estimate(delta: Expr, tau_W: Expr, gear: Expr, c_F: Expr, e_F10: Expr, c_W: Expr,
                          e_W10: Expr, limit: Expr) -> Expr:
    """(13) τ̂_iF = tan(sat(c_iF e_iF10 [Δq_i − Δq_iW(τ_iW)/γ_i], ±limit))/c_iF.

    E5: the first argument is the measured total torsion Δq_i (printed Δq_iF); by (4) the
    wave-generator part Δq_iW(τ_iW)/γ_i, from (11) with τ_iW from (14), is removed from it.
    E9: ``limit`` from :func:`tan_clamp_limit` keeps the argument away from the tan singularity.
    """
    dq_F = delta - wave_generator_torsion(tau_W, c_W, e_W10) / gear
    arg = c_F * e_F10 * dq_F
    return sp.tan(sp.Min(sp.Max(arg, -limit), limit)) / c_F
