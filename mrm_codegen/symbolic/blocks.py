"""The building blocks the proposed law (``controller.py``), the baseline (``baseline.py``) and the
component laws (``components.py``) share: each piece is written once here and named into a
:class:`~mrm_codegen.symbolic.ir.Builder`, so the three cannot drift apart.

| block | equations | used by |
|---|---|---|
| :func:`input_gain` | (21) | step, baseline, components u1, u2, u3, w_a_update |
| :func:`velocity_estimate` | (2), docs/plant.md §6 | step, baseline |
| :func:`tracking_errors`, :func:`velocity_error` | (24) | step, baseline; component u1 |
| :func:`torque_estimate` | (2), (11), (13), (14) | step, baseline, component torque_estimate |
| :func:`model_compensation` | (16), (32) | step, baseline, component u1 |
| :func:`front_end` | the five above, docs/controller.md steps 1–4 | step, baseline |
| :func:`initial_front_end` | (24) at rest | init, baseline init |
| :func:`critic_features` | (51), (52) | step, baseline, components u3, p_hat, grad_sigma_c, w_c/w_a/w_p_update |
| :func:`value_gradient` | (64) | step, baseline, components u3, p_hat, w_a/w_p_update |
| :func:`measured_ldot` | (57), A9 (a) | step, baseline |
| :func:`critic_weight_step` | (26), (57) | step, baseline, component w_c_update |
| :func:`euler_step` | forward Euler of (36)–(68) | every weight update |

A block takes the joint prefix ``J`` (``"j1_"`` in step and baseline, ``""`` in the joint-independent
components) and, where the callers' intermediate names differ, the name to give the result, so the
generated identifiers stay those of docs/controller.md.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import sympy as sp

from mrm_codegen.symbolic import basis, compliance, control_law, critic, joint_model
from mrm_codegen.symbolic.ir import Builder, real
from mrm_codegen.symbolic.layout import Structure

Expr = sp.Expr
#: a joint's state block as the laws index it: every field a list (scalars as one-element lists)
StateBlock = dict[str, list[Expr]]


def state_lists(fields: Mapping[str, Expr | list[Expr]]) -> StateBlock:
    """A state block from a layout's symbols, every field as a list (scalars as one-element lists)."""
    return {k: v if isinstance(v, list) else [v] for k, v in fields.items()}


def lowpass_omega(f_hz: Expr) -> Expr:
    """ω = 2π f_c of a first-order low-pass at cutoff f_c [Hz] (docs/plant.md §6, A9)."""
    return 2 * sp.pi * f_hz


def euler_step(values: Sequence[Expr], rates: Sequence[Expr], T: Expr) -> list[Expr]:
    """Forward Euler x⁺ = x + T ẋ of a vector (36), (38), (42), (57), (67), (68), elementwise."""
    return [control_law.forward_euler(x, xd, T) for x, xd in zip(values, rates, strict=True)]


def input_gain(b: Builder, J: str, P: Mapping[str, Expr]) -> Expr:
    """(21) B_i = 1/(I_im γ_i)."""
    return b.let(J + "B", joint_model.input_gain(P["motor_inertia"], P["gear"]), "(21)", "input gain B_i")


def velocity_estimate(b: Builder, st: Structure, J: str, P: Mapping[str, Expr], m: Mapping[str, Expr],
                      x: StateBlock, T: Expr) -> tuple[Expr, Expr]:
    """docs/plant.md §6: the velocity source's position (link encoder, or (2) the motor angle on the
    link side θ/γ), differenced and low-passed: returns (position, x_i2)."""
    if st.velocity_source == "link":
        pos = m["q_link"]
    else:
        pos = b.let(J + "pos_motor", m["theta_motor"] / P["gear"], "(2)", "motor angle on the link side")
    v_raw = b.let(J + "v_raw", (pos - x["pos_prev"][0]) / T, "docs/plant.md §6", "differenced velocity")
    x2 = b.let(J + "x2", control_law.first_order_lowpass(x["vel_filt"][0], v_raw,
                                                         lowpass_omega(P["velocity_filter_hz"]), T),
               "docs/plant.md §6", "filtered velocity x_i2")
    return pos, x2


def velocity_error(b: Builder, J: str, x2: Expr, qd_d: Expr) -> Expr:
    """(24) ė_i = x_i2 − ẋ_id."""
    return b.let(J + "edot", control_law.tracking_error(x2, qd_d), "(24)", "velocity error")


def tracking_errors(b: Builder, J: str, P: Mapping[str, Expr], m: Mapping[str, Expr], r: Mapping[str, Expr],
                    x2: Expr) -> tuple[Expr, Expr, Expr]:
    """(24) e_i = q_i − q_id, ė_i = x_i2 − q̇_id, l_i = ė_i + α_ie e_i: returns (e, ė, l)."""
    e = b.let(J + "e", control_law.tracking_error(m["q_link"], r["q_d"]), "(24)", "position error")
    edot = velocity_error(b, J, x2, r["qd_d"])
    l = b.let(J + "l", control_law.filtered_error(e, edot, P["alpha_e"]), "(24)", "filtered error")
    return e, edot, l


def torque_estimate(b: Builder, st: Structure, J: str, P: Mapping[str, Expr], m: Mapping[str, Expr],
                    name: str = "tau_F_hat") -> Expr:
    """(2) total torsion (E7 sign), (14) wave-generator torque, (13) the joint torque estimate τ̂_iF with
    the (11) stiffening and the E9 tan clamp; the result is named ``J + name``."""
    delta = b.let(J + "delta", compliance.total_torsion(m["q_link"], m["theta_motor"], P["gear"], st.torsion_sign),
                  "(2)", f"total torsion, E7 sign '{st.torsion_sign}'")
    tau_W = compliance.wave_generator_torque(m["tau_motor"])
    limit = b.let(J + "tan_limit", compliance.tan_clamp_limit(P["c_F"], P["tau_clamp"]), "(13)", "E9 clamp")
    return b.let(J + name, compliance.joint_torque_estimate(delta, tau_W, P["gear"], P["c_F"], P["e_F10"],
                                                            P["c_W"], P["e_W10"], limit),
                 "(13)", "joint torque estimate (E5, E9)")


def model_compensation(b: Builder, st: Structure, J: str, P: Mapping[str, Expr], x2: Expr, tau_F: Expr, B: Expr,
                       qdd_d: Expr, edot: Expr, name: str = "u1") -> tuple[Expr, Expr]:
    """(16) nominal friction F̂_i(x_i2) (A14 smoothing when switched on) and (32) u_i1, named ``J + name``:
    returns (F̂_i, u_i1)."""
    smoothing = P["friction_eps"] if st.friction_smoothing else None
    F_hat = b.let(J + "F_hat", joint_model.nominal_friction(x2, P["fb"], P["fc"], P["fs"], P["ftau"], smoothing),
                  "(16)", "nominal friction at x_i2")
    u1 = b.let(J + name, control_law.model_compensation(F_hat, tau_F, P["gear"], B, qdd_d, edot, P["alpha_e"]),
               "(32)", "model compensation u_i1")
    return F_hat, u1


@dataclass
class FrontEnd:
    """Steps 1–4 of docs/controller.md for one joint: what the proposed law and the baseline
    (docs/baseline.md B1) share."""

    B: Expr
    pos: Expr
    x2: Expr
    e: Expr
    edot: Expr
    l: Expr
    tau_F: Expr
    F_hat: Expr
    u1: Expr


def front_end(b: Builder, st: Structure, i: int, T: Expr, P: Mapping[str, Expr], m: Mapping[str, Expr],
              r: Mapping[str, Expr], x: StateBlock) -> FrontEnd:
    """Joint ``i``: (21), the velocity estimate, (24), (2)/(11)/(13)/(14) with E5/E7/E9, (16) and (32)."""
    J = f"j{i + 1}_"
    B = input_gain(b, J, P)
    pos, x2 = velocity_estimate(b, st, J, P, m, x, T)            # 1. measurements and velocity estimate
    e, edot, l = tracking_errors(b, J, P, m, r, x2)              # 2. filtered error
    tau_F = torque_estimate(b, st, J, P, m)                      # 3. joint torque estimate
    if "tauF" in st.ablations:  # docs/baseline.md B2: no joint-torque feedback
        tau_F = sp.Integer(0)
    F_hat, u1 = model_compensation(b, st, J, P, x2, tau_F, B, r["qdd_d"], edot)  # 4. model compensation
    return FrontEnd(B, pos, x2, e, edot, l, tau_F, F_hat, u1)


def initial_front_end(b: Builder, st: Structure, J: str, P: Mapping[str, Expr], m: Mapping[str, Expr],
                      r: Mapping[str, Expr]) -> tuple[Expr, Expr, Expr]:
    """First sample, robot at rest (x_i2 = 0): (24) e_i(0), l_i(0) and the velocity source's position."""
    e0 = b.let(J + "e0", control_law.tracking_error(m["q_link"], r["q_d"]), "(24)", "initial error")
    l0 = b.let(J + "l0", control_law.filtered_error(e0, -r["qd_d"], P["alpha_e"]), "(24)",
               "initial filtered error at rest")
    pos = m["q_link"] if st.velocity_source == "link" else m["theta_motor"] / P["gear"]
    return e0, l0, pos


def critic_features(b: Builder, st: Structure, J: str, P: Mapping[str, Expr], l: Expr) -> tuple[list[Expr], list[Expr]]:
    """Critic basis σ_ic(l) (51) (A13) and ∇σ_ic(l) (52) by differentiation, sharing their exp calls."""
    ls = real("_l")
    sig = basis.critic_basis(ls, st.critic_basis, st.n_hidden_c, P["critic_scale"], P["critic_width"])
    grad = basis.gradient(sig, ls)
    sig = [e.xreplace({ls: l}) for e in sig]
    b.hoist_calls(J + "g_c", sig, "(51)", "critic Gaussian (shared by the basis and its gradient)")
    sig_c = b.let_vector(J + "sigma_c", sig, "(51)", "critic basis (A13)")
    grad_c = b.let_vector(J + "grad_sigma_c", [e.xreplace({ls: l}) for e in grad], "(52)",
                          "nabla sigma_c, by differentiation")
    return sig_c, grad_c


def value_gradient(b: Builder, J: str, w_c: Sequence[Expr], grad_c: Sequence[Expr]) -> Expr:
    """(64) ∂Ĵ_i/∂l_i = ∇σ_ic(l_i)ᵀŵ_ic (A8)."""
    return b.let(J + "grad_J", critic.value_gradient(w_c, grad_c), "(64)", "dJ/dl (A8)")


def measured_ldot(b: Builder, J: str, l: Expr, x: StateBlock, P: Mapping[str, Expr], T: Expr) -> tuple[Expr, Expr]:
    """(57) with A9 (a): l differenced and passed through the first-order low-pass (the l̇ filter);
    returns (raw, filtered)."""
    ldot_raw = b.let(J + "ldot_raw", (l - x["l_prev"][0]) / T, "(57)", "differenced l (A9a)")
    ldot_filt = b.let(J + "ldot_lp", control_law.first_order_lowpass(x["ldot_filt"][0], ldot_raw,
                                                                     lowpass_omega(P["ldot_filter_hz"]), T),
                      "(57)", "filtered l-dot (A9a)")
    return ldot_raw, ldot_filt


def critic_weight_step(b: Builder, J: str, grad_c: Sequence[Expr], ldot: Expr, w_c: Sequence[Expr], utility: Expr,
                       utility_note: str, alpha_c: Expr, T: Expr) -> tuple[Expr, list[Expr]]:
    """(57) the critic regressor ψ_ic = ∇σ_ic l̇_i, the utility (26) (given, named ``J + "U"``) and the
    forward-Euler step of the critic weights: returns (U, ŵ_ic⁺)."""
    psi = b.let_vector(J + "psi_c", critic.critic_regressor(grad_c, ldot), "(57)", "critic regressor p_ic")
    U = b.let(J + "U", utility, "(26)", utility_note)
    return U, euler_step(w_c, critic.critic_weight_rate(psi, w_c, U, alpha_c), T)
