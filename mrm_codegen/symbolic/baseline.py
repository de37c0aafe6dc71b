"""The "existing method" baseline (docs/baseline.md B1) — NOT the paper's controller; the paper only cites it.

u_i = sat_umax(u_i1 + u_i,rob + u_i,HJB):
* u_i1: the same model compensation (32), including the joint-torque estimate τ̂_iF of (13);
* u_i,rob = −k_r sat(l_i/φ_b): a robust switching term with a boundary layer (the one new function,
  :func:`robust_switching_term`);
* u_i,HJB = −½R_i⁻¹B_i∇σ_icᵀŵ_ic: a critic-only HJB ADP term, i.e. (64) with the p-player removed
  (γ_ip → ∞, no p̂), the critic trained by (57) with U_i = Q_i l_i² + R_i u_HJB²;
* no identifier (u_i2 = 0) and no actors.

Everything but the robust term is built from the paper's equation functions and the blocks the
proposed law uses (``blocks.py``: front end, critic features, l̇ filter, critic update). k_r is tuned in the
simulation (``mrm_codegen/simulate/baseline_tuning.py``) so that the baseline's mean |u| is 1.12× the
proposed method's, the Table 2 ratio; φ_b is fixed (:data:`BOUNDARY_LAYER`).
The ports mirror the proposed controller's: (state, meas, ref, params) → (u, state_next, diag).

B4, the strong "existing method" (docs/baseline.md B4, method ``super_twisting``; NOT from the paper either):
the same law with u_i,rob replaced by a super-twisting term on l_i, which has integral action
(:func:`super_twisting_term`, :func:`super_twisting_rate`, one state v_i more); its gains (k1, k2) are tuned by
``mrm_codegen/simulate/super_twisting_tuning.py`` at the proposed method's torque total variation.
"""

from __future__ import annotations

from typing import Any

import sympy as sp

from mrm_codegen.symbolic import control_law, critic
from mrm_codegen.symbolic.blocks import (
    critic_features,
    critic_weight_step,
    front_end,
    initial_front_end,
    measured_ldot,
    state_lists,
    value_gradient,
)
from mrm_codegen.symbolic.ir import Builder, Function
from mrm_codegen.symbolic.layout import (
    MEAS,
    PERIOD,
    REF,
    U_FIELDS,
    Structure,
    joint_param_fields,
    joint_signal_layout,
    state_layout,
)
from mrm_codegen.symbolic.port_layout import Field, Layout

Expr = sp.Expr

#: φ_b [rad/s], the boundary layer of sat(l/φ_b) [PROP]. 0.1 rad/s: on the reference spec, of the grid
#: φ_b ∈ {0.003, 0.01, 0.03, 0.1, 0.3} rad/s this width gives the baseline its lowest mean |e| at the Table 2
#: torque ratio (docs/simulation.md); narrower layers make the sampled switching chatter (mean |u| grows
#: faster than accuracy improves), wider ones leave a large steady filtered error.
BOUNDARY_LAYER = 0.1

#: the declared controller parameters (symbolic/layout.py JOINT_PARAM_FIELDS) the baseline uses; a gain of
#: the proposed law only is not listed here, so adding one does not touch the baseline
_USED = ("gear", "motor_inertia", "fb", "fc", "fs", "ftau", "c_F", "e_F10", "c_W", "e_W10", "tau_clamp", "u_max",
         "alpha_e", "alpha_c", "Q", "R", "critic_scale", "critic_width", "velocity_filter_hz", "ldot_filter_hz",
         "friction_eps")
#: φ_st [rad/s], the boundary layer of the super-twisting term (docs/baseline.md B4) [PROP]: sat(l/φ_st) in place
#: of sgn(l), so that the sampled term does not switch on the count noise of l (a few 1e-3 rad/s on the reference
#: spec). Fixed, like φ_b, while (k1, k2) are tuned: on the reference spec, of φ_st ∈ {0.03, 0.1, 0.3, 1, 3, 10}
#: rad/s at the same small-signal rates, 0.3 is the narrowest layer with the lowest mean |e| (narrower ones cap
#: the integral rate at k2 during collisions and lose up to 40×; wider ones change nothing, |l| stays below 0.3)
ST_BOUNDARY_LAYER = 0.3

#: the robust terms (method name → docs/baseline.md section): B1 the switching term, B4 super-twisting
ROBUST = {"baseline": "B1", "super_twisting": "B4"}

#: each method's own parameters, after the shared ones
_OWN = {
    "baseline": (
        Field("k_r", "Nm", "robust switching gain (docs/baseline.md B1, tuned)"),
        Field("phi_b", "rad/s", "boundary layer of the switching term (docs/baseline.md B1)"),
    ),
    "super_twisting": (
        Field("k1", "Nm*s^0.5/rad^0.5", "super-twisting proportional gain (docs/baseline.md B4, tuned)"),
        Field("k2", "Nm/s", "super-twisting integral gain (docs/baseline.md B4, tuned)"),
        Field("phi_st", "rad/s", "boundary layer of the super-twisting sgn (docs/baseline.md B4)"),
    ),
}
#: the gains the tuning sets, per joint, in the order of ``baseline_gains`` (make_scenario)
GAINS = {"baseline": ("k_r",), "super_twisting": ("k1", "k2")}


def _check(method: str) -> None:
    if method not in ROBUST:
        raise ValueError(f"baseline method {method!r}: expected one of {', '.join(ROBUST)}")


def baseline_joint_param_fields(method: str = "baseline") -> tuple[Field, ...]:
    """The per-joint scalars of the baseline's ``params``: the used declared ones, then the method's own."""
    _check(method)
    return (*(f for f in joint_param_fields() if f.name in _USED), *_OWN[method])


def baseline_param_layout(st: Structure, method: str = "baseline") -> Layout:
    """The baseline's ``params`` port: T, then per joint its scalars and w_c0 (A13, no p-player)."""
    joints = tuple((*baseline_joint_param_fields(method),
                    Field("w_c0", "1", "initial critic weights (A13, no p-player)", st.n_hidden_c, vector=True,
                          source="critic"))
                   for _ in range(st.n))
    period = Field("T", "s", "controller sampling period", source=PERIOD.source)
    return Layout("params", "baseline parameters", (period,), joints)


BASELINE_DIAG: tuple[tuple[str, str, str], ...] = (
    ("x2", "rad/s", "velocity estimate x_i2"),
    ("e", "rad", "position error e_i (24)"),
    ("edot", "rad/s", "velocity error (24)"),
    ("l", "rad/s", "filtered error l_i (24)"),
    ("tau_F_hat", "Nm", "joint torque estimate (13)"),
    ("u1", "Nm", "model compensation u_i1 (32)"),
    ("u_rob", "Nm", "robust term: switching (docs/baseline.md B1) or super-twisting (B4)"),
    ("u3", "Nm", "critic-only HJB term (64) without the p-player"),
    ("J_hat", "1", "critic value (55)"),
    ("U", "1", "utility Q l^2 + R u_HJB^2"),
    ("ldot", "rad/s^2", "l-dot in the critic regressor (A9)"),
    ("u_unsat", "Nm", "u_i1 + u_rob + u_HJB before saturation"),
)


def robust_switching_term(l: Expr, k_r: Expr, phi_b: Expr) -> Expr:
    """docs/baseline.md B1 (not in the paper): u_rob = −k_r sat(l_i/φ_b), sat(x) = min(max(x, −1), 1).

    The classical sliding-mode robust term on the filtered error with a boundary layer φ_b; for
    φ_b → 0 it is −k_r sgn(l_i)."""
    return -k_r * _sat(l / phi_b)


def _sat(x: Expr) -> Expr:
    """sat(x) = min(max(x, −1), 1), the boundary-layer sgn of docs/baseline.md B1 and B4."""
    return sp.Min(sp.Max(x, -1), 1)


def super_twisting_term(l: Expr, v: Expr, k1: Expr, phi: Expr) -> Expr:
    """docs/baseline.md B4 (not in the paper): u_st = −k1 max(|l_i|, φ_st)^½ sat(l_i/φ_st) + v_i.

    The super-twisting algorithm on the filtered error l_i of (24) with a boundary layer φ_st: outside it the
    classical −k1 |l|^½ sgn(l) + v, inside it the line through the layer's edges, −k1 l/√φ_st + v (a finite
    gain where |l|^½ sgn(l) has an infinite one); v_i is its integral state (:func:`super_twisting_rate`)."""
    return -k1 * sp.sqrt(sp.Max(sp.Abs(l), phi)) * _sat(l / phi) + v


def super_twisting_rate(l: Expr, k2: Expr, phi: Expr) -> Expr:
    """docs/baseline.md B4 (not in the paper): v̇_i = −k2 sat(l_i/φ_st), the integral action of the
    super-twisting term, integrated by the controller's forward Euler at T (v⁺ = v − T k2 sat(l/φ_st))."""
    return -k2 * _sat(l / phi)


#: the proposed law's state fields the baseline keeps (no identifier, no actors)
_BASELINE_STATE = ("w_c", "pos_prev", "vel_filt", "l_prev", "ldot_filt")
#: B4's integral state, after them
_ST_STATE = ("v_st", 1, "Nm", "super-twisting integral v_i (docs/baseline.md B4)")


def state_fields(st: Structure, method: str = "baseline") -> list[tuple[str, int, str, str]]:
    _check(method)
    kept = [f for f in st.state_fields() if f[0] in _BASELINE_STATE]
    return kept + ([_ST_STATE] if method == "super_twisting" else [])


def _state_layout(st: Structure, port: str, description: str, method: str) -> Layout:
    return state_layout(st.n, state_fields(st, method), port, description)


def _ports(st: Structure, with_state: bool, method: str):
    pport, shared, P = baseline_param_layout(st, method).symbols()
    T = shared["T"]
    mport, _, m = joint_signal_layout("meas", "measurements", MEAS, st.n).symbols()
    rport, _, r = joint_signal_layout("ref", "reference sample", REF, st.n).symbols()
    sport, _, xs = _state_layout(st, "state", "baseline state, per joint", method).symbols()
    x = [state_lists(fields) for fields in xs] if with_state else []  # init has no state input
    return T, P, m, r, x, pport, mport, rport, sport


def _joint(b: Builder, st: Structure, i: int, T: Expr, P: dict, m: dict, r: dict, x: dict, method: str):
    J = f"j{i + 1}_"
    fe = front_end(b, st, i, T, P, m, r, x)  # §0 steps 1–4, shared with the proposed law
    B, pos, x2, e, edot, l, tau_F, u1 = fe.B, fe.pos, fe.x2, fe.e, fe.edot, fe.l, fe.tau_F, fe.u1
    sec = f"docs/baseline.md {ROBUST[method]}"
    if method == "super_twisting":
        v = x["v_st"][0]
        u_rob = b.let(J + "u_rob", super_twisting_term(l, v, P["k1"], P["phi_st"]), sec, "super-twisting term")
        v_next = b.let(J + "v_st_next", control_law.forward_euler(v, super_twisting_rate(l, P["k2"], P["phi_st"]), T),
                       sec, "super-twisting integral, forward Euler")
    else:
        u_rob = b.let(J + "u_rob", robust_switching_term(l, P["k_r"], P["phi_b"]), sec, "robust term")
    sig_c, grad_c = critic_features(b, st, J, P, l)
    w_c = x["w_c"]
    gJ = value_gradient(b, J, w_c, grad_c)
    u_hjb = b.let(J + "u_hjb", control_law.zero_sum_control(gJ, P["R"], B), "(64)", "HJB term, no p-player")
    u_unsat = b.let(J + "u_unsat", u1 + u_rob + u_hjb, sec, "sum before saturation")
    u = b.let(J + "u", control_law.applied_torque(u1, u_rob, u_hjb, P["u_max"]), "(71)", "applied torque")
    _, ldot_f = measured_ldot(b, J, l, x, P, T)
    ldot = ldot_f if st.ldot_source == "measured" else b.let(J + "ldot_model", B * u_hjb, "(57)",
                                                              "game model without p-player")
    U, w_c_next = critic_weight_step(b, J, grad_c, ldot, w_c,
                                     critic.utility(l, u_hjb if st.utility_u == "u3" else u, sp.Integer(0), P["Q"],
                                                    P["R"], sp.Integer(1)),
                                     "utility without the p-player", P["alpha_c"], T)
    J_hat = b.let(J + "J_hat", critic.value_estimate(w_c, sig_c), "(55)", "critic value")
    nxt = {"w_c": w_c_next,
           "pos_prev": [pos], "vel_filt": [x2], "l_prev": [l], "ldot_filt": [ldot_f]}
    if method == "super_twisting":
        nxt["v_st"] = [v_next]
    diag = {"x2": x2, "e": e, "edot": edot, "l": l, "tau_F_hat": tau_F, "u1": u1, "u_rob": u_rob, "u3": u_hjb,
            "J_hat": J_hat, "U": U, "ldot": ldot, "u_unsat": u_unsat}
    return u, nxt, diag


def build_baseline_step(st: Structure, method: str = "baseline") -> Function:
    b = Builder()
    T, P, m, r, x, pport, mport, rport, sport = _ports(st, True, method)
    joints = [_joint(b, st, i, T, P[i], m[i], r[i], x[i], method) for i in range(st.n)]
    # the torque command has the proposed law's layout (the loops and the plant read either through it)
    u_out = joint_signal_layout("u", "motor torque command (71)", U_FIELDS, st.n).bind(
        {}, [{"u": u} for u, _, _ in joints])
    nxt_out = _state_layout(st, "state_next", "baseline state at the next sample", method).bind(
        {}, [n for _, n, _ in joints])
    diag_out = joint_signal_layout("diag", "diagnostics", BASELINE_DIAG, st.n).bind({}, [d for _, _, d in joints])
    sec = f"docs/baseline.md {ROBUST[method]}"
    name = "baseline_step" if method == "baseline" else f"{method}_step"
    return b.function(name, f"the 'existing method' baseline ({sec}), one sample",
                      ("(2)", "(13)", "(16)", "(24)", "(32)", "(51)", "(52)", "(55)", "(57)", "(64)", "(71)", sec),
                      (sport, mport, rport, pport), (u_out, nxt_out, diag_out))


def build_baseline_init(st: Structure, method: str = "baseline") -> Function:
    b = Builder()
    _, P, m, r, _, pport, mport, rport, _ = _ports(st, False, method)
    init = []
    for i in range(st.n):
        J = f"j{i + 1}_"
        _, l0, pos = initial_front_end(b, st, J, P[i], m[i], r[i])
        init.append({"w_c": list(P[i]["w_c0"]), "pos_prev": [pos], "vel_filt": [sp.Integer(0)], "l_prev": [l0],
                     "ldot_filt": [sp.Integer(0)], **({"v_st": [sp.Integer(0)]} if method == "super_twisting" else {})})
    out = _state_layout(st, "state0", "initial baseline state", method).bind({}, init)
    name = "baseline_init" if method == "baseline" else f"{method}_init"
    return b.function(name, "initial baseline state (B4: v_i(0) = 0)", ("(24)",), (mport, rport, pport), (out,))


def baseline_param_values(spec, gains: list[float], phi_b: float = BOUNDARY_LAYER,
                          method: str = "baseline") -> list[float]:
    """The baseline ``params`` vector; ``gains`` per joint :data:`GAINS` of ``method`` (B1: k_r of each joint;
    B4: k1, k2 of joint 1, then of joint 2, …), ``phi_b`` B1's boundary layer (B4's is
    :data:`ST_BOUNDARY_LAYER`). The critic starts from the HJB solution of the reduced error
    system without the p-player (γ_ip → ∞: P = √(Q R)/B), fitted like the proposed method's "game"
    initialisation (A13), or from 0 when the spec says ``critic_init = "zero"``."""
    from mrm_codegen.symbolic.parameters import critic_game_weights, joint_param_values, scalar_game_value

    _check(method)
    st = Structure.from_spec(spec)
    k = len(GAINS[method])
    if len(gains) != k * spec.n:
        raise ValueError(f"{len(gains)} gains for {method}: expected {k * spec.n} ({', '.join(GAINS[method])} "
                         "per joint)")
    joints = []
    for i in range(spec.n):
        own = dict(zip(GAINS[method], gains[k * i:k * i + k], strict=True))
        own.update({"phi_b": phi_b} if method == "baseline" else {"phi_st": ST_BOUNDARY_LAYER})
        jp: dict[str, Any] = {**joint_param_values(spec, i), **own}
        if st.critic_init == "game":
            B = 1.0 / (jp["motor_inertia"] * jp["gear"])
            P = scalar_game_value(jp["Q"], jp["R"], B, float("inf"))
            jp["w_c0"] = list(critic_game_weights(st.critic_basis, st.n_hidden_c, jp["critic_scale"],
                                                  jp["critic_width"], P, spec.critic.fit_range))
        else:
            jp["w_c0"] = [0.0] * st.n_hidden_c
        joints.append(jp)
    return baseline_param_layout(st, method).vector({"T": spec.controller.sample_period}, joints)
