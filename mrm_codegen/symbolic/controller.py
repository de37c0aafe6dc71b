"""The decentralized ACI controller as IR functions: ``init`` and ``step`` (the component laws are
``components.py``).

``step``: (state, measurements, reference, parameters) → (torque command, next state, diagnostics)
for an n-joint stack, n copies of the per-joint law (the identifier of joint i also sees the
reference of the lower joints, A2). The sample order is that of docs/controller.md, with the errata applied in
the equation functions this module calls; no equation is written here, only wired. The pieces the baseline
and the component laws share with it (front end, critic features, l̇ filter, critic update) are
``blocks.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from mrm_codegen.symbolic import basis, control_law, critic, identifier, joint_model
from mrm_codegen.symbolic.blocks import (
    critic_features,
    critic_weight_step,
    euler_step,
    front_end,
    initial_front_end,
    measured_ldot,
    state_lists,
    value_gradient,
)
from mrm_codegen.symbolic.ir import Builder, Function, Port, real
from mrm_codegen.symbolic.layout import (
    DIAG,
    MEAS,
    REF,
    U_FIELDS,
    Structure,
    joint_param_fields,
    joint_signal_layout,
    param_layout,
    state_layout,
)

Expr = sp.Expr


@dataclass
class JointParams:
    """Symbols of one joint's parameter block."""

    s: dict[str, Expr]
    id_scale: list[Expr]      # normalisation of each x_v component (A5)
    id_centres: list[list[Expr]]  # N_h × dim
    w_c0: list[Expr]

    def __getitem__(self, name: str) -> Expr:
        """The declared scalar ``name`` (``P["alpha_iv"]``: the spelling of every law, components and baseline
        included)."""
        return self.s[name]


def _param_port(st: Structure) -> tuple[Port, Expr, list[JointParams]]:
    port, shared, per = param_layout(st).symbols()
    joints = [JointParams({f.name: p[f.name] for f in joint_param_fields()}, p["id_scale"],
                          [p[f"id_c{k}"] for k in range(st.n_hidden_id)], p["w_c0"])
              for p in per]
    return port, shared["T"], joints


def _vec_port(name: str, desc: str, fields: Sequence[tuple[str, str, str]], n: int) -> tuple[Port, list[dict]]:
    port, _, per = joint_signal_layout(name, desc, fields, n).symbols()
    return port, per


def _state_port(st: Structure, name: str = "state") -> tuple[Port, list[dict[str, list[Expr]]]]:
    port, _, per = state_layout(st.n, st.state_fields(), name).symbols()
    return port, [state_lists(x) for x in per]


def _identifier_basis(b: Builder, st: Structure, i: int, P: JointParams, refs: list[dict], x_id: Expr,
                      tag: str) -> tuple[list[Expr], list[Expr]]:
    """σ_iv and σ'_iv = ∂σ_iv/∂x̂_iv (A4) at identifier state value ``x_id`` (A3).

    The squared distance of (34) is split into the reference part (named once per neuron; it does
    not depend on x̂_iv) and the identifier-state part, so differentiating with respect to x̂_iv only
    touches the small part and generation stays fast for many joints.
    """
    comps: list[Expr] = []
    for j in st.id_reference_joints(i):
        comps += [refs[j]["q_d"], refs[j]["qd_d"]]
    xs = real(f"_xid_{tag}{i}")  # differentiation variable for the identifier-state component
    xv = [c / sc for c, sc in zip([*comps, xs], P.id_scale, strict=True)]
    sig_exprs = []
    for k, c in enumerate(P.id_centres):
        r_ref = b.let(f"j{i + 1}_r2_ref{tag}_{k}", basis.squared_distance(xv[:-1], c[:-1]), "(34)",
                      "reference part of the squared distance")
        sig_exprs.append(basis.gaussian_of_distance(r_ref + basis.squared_distance(xv[-1:], c[-1:]), P["id_width"]))
    dsig_exprs = basis.gradient(sig_exprs, xs)
    sigma = b.let_vector(f"j{i + 1}_sigma_iv{tag}", [e.xreplace({xs: x_id}) for e in sig_exprs], "(34)",
                         "identifier Gaussian activation")
    dsigma = b.let_vector(f"j{i + 1}_dsigma_iv{tag}", [e.xreplace({xs: x_id}) for e in dsig_exprs], "(42)",
                          "sigma'_iv = d sigma_iv / d xhat_iv, by differentiation of (34)")
    return sigma, dsigma


def _joint_law(b: Builder, st: Structure, i: int, T: Expr, P: JointParams, m: dict, refs: list[dict],
               x: dict[str, list[Expr]]) -> tuple[Expr, dict[str, Expr], dict[str, list[Expr]]]:
    """One joint, one sample (docs/controller.md steps 1–9). Returns (u_i, diagnostics, next state)."""
    J = f"j{i + 1}_"
    r = refs[i]
    fe = front_end(b, st, i, T, P.s, m, r, x)
    B, pos, x2, e, edot, l, tau_F, F_hat, u1 = fe.B, fe.pos, fe.x2, fe.e, fe.edot, fe.l, fe.tau_F, fe.F_hat, fe.u1
    phi = b.let(J + "phi", joint_model.known_dynamics(F_hat, tau_F, P["gear"], B), "(22)", "known dynamics phi_i")
    # 5. identifier output (34), (36), (37)
    x_iv = x2 if st.identifier_state == "velocity" else l
    xhat = x["xhat_iv"][0]
    x_nn = xhat if st.id_nn_input == "estimated" else x_iv
    sigma, dsigma = _identifier_basis(b, st, i, P, refs, x_nn, "")
    e_iv = b.let(J + "e_iv", identifier.identifier_error(x_iv, xhat), "(37)", "identifier error")
    delta_iv = b.let(J + "delta_iv", identifier.rise_feedback(e_iv, x["xi_lin"][0], x["xi_sgn"][0], P["alpha_iv"]),
                     "(37)", "RISE feedback")
    nn = b.let(J + "nn_iv", identifier.nn_output(x["w_iv"], sigma), "(36)", "identifier NN output")
    if "nn" in st.ablations:  # docs/baseline.md B3: ŵ_ivᵀσ_iv ≡ 0 in (36), (39), (50); RISE (37) stays
        nn = sp.Integer(0)
    nu_hat = b.let(J + "nu_hat", identifier.lumped_uncertainty_estimate(nn, delta_iv), "(39)", "nu_i + p_i estimate")
    # 6. learning compensation (50)
    u2 = b.let(J + "u2", control_law.learning_compensation(nn, e_iv, x["xi_lin"][0], x["xi_sgn"][0], P["alpha_iv"],
                                                           B, st.u2_sgn),
               "(50)", f"learning compensation u_i2 (E4 u2_sgn={st.u2_sgn})")
    if "u2" in st.ablations:  # docs/baseline.md B2: no identifier compensation
        u2 = sp.Integer(0)
    # 7. zero-sum part (64), (65); actors (61), (62)
    sig_c, grad_c = critic_features(b, st, J, P.s, l)
    w_c, w_a, w_p = x["w_c"], x["w_a"], x["w_p"]
    gJ = value_gradient(b, J, w_c, grad_c)
    u3_c = b.let(J + "u3_critic", control_law.zero_sum_control(gJ, P["R"], B), "(64)", "zero-sum control")
    p_c = b.let(J + "p_critic", control_law.worst_case_disturbance(gJ, P["gamma_p"]), "(65)", "worst-case p")
    u3_a = b.let(J + "u3_actor", identifier.nn_output(w_a, sig_c), "(61)", "u-actor output (A12)")
    p_a = b.let(J + "p_actor", identifier.nn_output(w_p, sig_c), "(62)", "p-actor output (A12)")
    if "p_player" in st.ablations:  # docs/baseline.md B3: γ_ip → ∞, so (65) p̂_i ≡ 0 and the p-actor (62) ≡ 0;
        p_c = p_a = sp.Integer(0)   # with it the p² term of the utility (26) (A11) and p̂ in l̇ (A9c) vanish
    u3 = u3_c if st.u3_source == "critic" else u3_a
    if "u3" in st.ablations:  # docs/baseline.md B2: no zero-sum term
        u3 = sp.Integer(0)
    p_hat = p_c if st.utility_p == "critic" else p_a
    # 8. applied torque (71)
    u_unsat = b.let(J + "u_unsat", u1 + u2 + u3, "(71)", "u_i1 + u_i2 + u_i3")
    u = b.let(J + "u", control_law.applied_torque(u1, u2, u3, P["u_max"]), "(71)", "applied torque (saturated)")
    # 9. state updates
    u_iv_expr = identifier.identifier_input(phi, B, u, st.identifier_state, edot, P["alpha_e"], r["qdd_d"])
    u_iv = b.let(J + "u_iv", u_iv_expr, "(35)", f"identifier input (A1 {st.identifier_state})")
    xhat_dot = b.let(J + "xhat_dot", identifier.identifier_rate(nn, u_iv, delta_iv), "(36)", "identifier rate")
    dxi_lin, dxi_sgn = identifier.rise_integral_rates(e_iv, P["alpha_iv"], P["beta_iv"], P["gamma_iv"], P["eta_iv1"])
    w_iv_dot = identifier.identifier_weight_rate(P["P_v"], dsigma, xhat_dot, e_iv)
    w_iv_step = b.let_vector(J + "w_iv_euler", euler_step(x["w_iv"], w_iv_dot, T), "(42)",
                             "identifier weight Euler step")
    w_iv_next = identifier.ball_projection(w_iv_step, P["W_bar"])
    if "nn" in st.ablations:  # docs/baseline.md B3: no identifier NN, its weights (42) not updated
        w_iv_next = list(x["w_iv"])
    # critic regressor: l-dot source (A9)
    _, ldot_filt = measured_ldot(b, J, l, x, P.s, T)
    if st.ldot_source == "measured":
        ldot = ldot_filt
    elif st.ldot_source == "model":  # A9b: l̇ ≈ x̂̇_iv − ẍ_id + α_ie ė_i (velocity state), x̂̇_iv (l state)
        ldot = xhat_dot - r["qdd_d"] + P["alpha_e"] * edot if st.identifier_state == "velocity" else xhat_dot
    else:  # A9c: the game model l̇ = B û3 + p̂
        ldot = B * u3 + p_hat
    ldot = b.let(J + "ldot", ldot, "(57)", f"l-dot in the critic regressor (A9 {st.ldot_source})")
    u_pen = u3 if st.utility_u == "u3" else u
    U, w_c_next = critic_weight_step(b, J, grad_c, ldot, w_c,
                                     critic.utility(l, u_pen, p_hat, P["Q"], P["R"], P["gamma_p"]),
                                     f"utility (A10 {st.utility_u}, A11 {st.utility_p})", P["alpha_c"], T)
    e_a = b.let(J + "e_a", critic.actor_u_error(w_a, sig_c, u3_c), "(66)", "u-actor error")
    e_p = b.let(J + "e_p", critic.actor_p_error(w_p, sig_c, p_c), "(66)", "p-actor error")
    w_a_dot = critic.actor_weight_rate(sig_c, e_a, P["alpha_a"])
    w_p_dot = critic.actor_weight_rate(sig_c, e_p, P["alpha_p"])
    J_hat = b.let(J + "J_hat", critic.value_estimate(w_c, sig_c), "(55)", "critic value")

    euler = control_law.forward_euler
    nxt = {
        "xhat_iv": [euler(xhat, xhat_dot, T)],
        "xi_lin": [euler(x["xi_lin"][0], dxi_lin, T)],
        "xi_sgn": [euler(x["xi_sgn"][0], dxi_sgn, T)],
        "w_iv": w_iv_next,
        "w_c": w_c_next,
        "w_a": euler_step(w_a, w_a_dot, T),
        "w_p": list(w_p) if "p_player" in st.ablations else euler_step(w_p, w_p_dot, T),  # B3: (68) not run
        "pos_prev": [pos],
        "vel_filt": [x2],
        "l_prev": [l],
        "ldot_filt": [ldot_filt],
    }
    diag = {"x2": x2, "e": e, "edot": edot, "l": l, "tau_F_hat": tau_F, "u1": u1, "u2": u2, "u3": u3,
            "p_hat": p_hat, "nu_hat": nu_hat, "e_iv": e_iv, "J_hat": J_hat, "U": U, "ldot": ldot,
            "u3_actor": u3_a, "p_actor": p_a, "u_unsat": u_unsat}
    return u, diag, nxt


def build_step(st: Structure) -> Function:
    """The whole n-joint controller step (docs/controller.md), forward Euler at T."""
    b = Builder()
    params, T, P = _param_port(st)
    b.parameters(params)
    state, x = _state_port(st)
    meas, m = _vec_port("meas", "measurements: link/motor encoder angles, motor torque", MEAS, st.n)
    ref, r = _vec_port("ref", "reference trajectory sample", REF, st.n)
    per_joint = [_joint_law(b, st, i, T, P[i], m[i], r, x[i]) for i in range(st.n)]
    u_lay = joint_signal_layout("u", "motor torque command (71)", U_FIELDS, st.n)
    u_out = u_lay.bind({}, [{"u": u} for u, _, _ in per_joint])
    nxt_out = state_layout(st.n, st.state_fields(), "state_next", "controller state at the next sample").bind(
        {}, [nxt for _, _, nxt in per_joint])
    diag_out = joint_signal_layout("diag", "diagnostics", DIAG, st.n).bind({}, [diag for _, diag, _ in per_joint])
    return b.function(
        "step", "one sample of the decentralized ACI controller (docs/controller.md)",
        ("(2)", "(11)", "(13)", "(14)", "(16)", "(21)", "(22)", "(24)", "(32)", "(34)", "(35)", "(36)", "(37)",
         "(38)", "(39)", "(42)", "(50)", "(51)", "(52)", "(55)", "(57)", "(61)", "(62)", "(64)", "(65)", "(66)",
         "(67)", "(68)", "(71)"),
        (state, meas, ref, params), (u_out, nxt_out, diag_out))


def build_init(st: Structure) -> Function:
    """Initial controller state from the first measurement and reference sample (I2).

    x̂_iv(0) = q̇_id(0) − α_ie e_i(0) for the velocity state (so e_iv(0) = l_i(0)), x̂_iv(0) = 0 for
    the filtered-error state; Ξ_iv(0) = 0, ŵ_iv(0) = 0, ŵ_ic(0) = w_c0 (A13), actors 0 (Section IV),
    filters at rest (q̇(0) = 0).
    """
    b = Builder()
    params, _, P = _param_port(st)
    meas, m = _vec_port("meas", "first measurement sample", MEAS, st.n)
    ref, r = _vec_port("ref", "first reference sample", REF, st.n)
    init = []
    for i in range(st.n):
        J = f"j{i + 1}_"
        e0, l0, pos = initial_front_end(b, st, J, P[i].s, m[i], r[i])
        init.append({
            "xhat_iv": [r[i]["qd_d"] - P[i]["alpha_e"] * e0 if st.identifier_state == "velocity" else sp.Integer(0)],
            "xi_lin": [sp.Integer(0)], "xi_sgn": [sp.Integer(0)],
            "w_iv": [sp.Integer(0)] * st.n_hidden_id, "w_c": list(P[i].w_c0),
            "w_a": [sp.Integer(0)] * st.n_hidden_c, "w_p": [sp.Integer(0)] * st.n_hidden_c,
            "pos_prev": [pos], "vel_filt": [sp.Integer(0)], "l_prev": [l0], "ldot_filt": [sp.Integer(0)],
        })
    out = state_layout(st.n, st.state_fields(), "state0", "initial controller state").bind({}, init)
    return b.function("init", "initial controller state (I2)", ("(24)", "I2"), (meas, ref, params),
                      (out,))
