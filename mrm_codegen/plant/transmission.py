"""Harmonic-drive transmission of the plant: the torsion δ(τ_J) from (4), (8), (11) and its compliance.

δ(τ) = Δq_F(τ) + Δq_W(τ/γ)/γ is the total torsion (motor angle over γ minus link angle) that transmits
the joint torque τ (E7: the motor leads when it drives the link). The wave generator carries the
motor-side torque τ/γ. Both are built from :mod:`mrm_codegen.symbolic.compliance`, the same functions
the controller's estimate (13) inverts.
"""

from __future__ import annotations

import sympy as sp

from mrm_codegen.symbolic.compliance import flexspline_torsion, series_torsion, wave_generator_torsion

Expr = sp.Expr


def torsion(tau_J: Expr, gear: Expr, c_F: Expr, e_F10: Expr, c_W: Expr, e_W10: Expr) -> Expr:
    """δ(τ_J) by (4) with (8) and (11)."""
    return series_torsion(flexspline_torsion(tau_J, c_F, e_F10), wave_generator_torsion(tau_J / gear, c_W, e_W10),
                          gear)


def compliance(tau_J: Expr, gear: Expr, c_F: Expr, e_F10: Expr, c_W: Expr, e_W10: Expr) -> Expr:
    """C(τ) = dδ/dτ (docs/plant.md §1, P1), by differentiation of :func:`torsion`.

    δ is odd, so C is even: it is differentiated on τ > 0 (where sgn and |·| are smooth) and evaluated
    at |τ|. This avoids the DiracDelta that differentiating sgn(τ) at 0 would introduce; C is continuous.
    """
    t = sp.Symbol("_tau_pos", positive=True)
    c = sp.diff(torsion(t, gear, c_F, e_F10, c_W, e_W10), t)
    return c.subs(t, sp.Abs(tau_J))


def motor_angle(q_link: Expr, tau_J: Expr, gear: Expr, c_F: Expr, e_F10: Expr, c_W: Expr, e_W10: Expr) -> Expr:
    """θ_m = γ (q + δ(τ_J)): the motor angle that transmits τ_J (P0 synthesises the encoder from it)."""
    return gear * (q_link + torsion(tau_J, gear, c_F, e_F10, c_W, e_W10))
