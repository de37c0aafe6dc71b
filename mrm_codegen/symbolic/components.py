"""The component laws of the controller as separate IR functions (issue 3), one joint each.

Each function is wired from the equation functions and the blocks it shares with ``step``
(``blocks.py``: torque estimate, model compensation, critic features, value gradient, critic update); no
equation is written here. Every port is a :class:`~mrm_codegen.symbolic.port_layout.Layout`, with a
joint-independent layout: the per-joint parameter block ``jparams`` = [T, the scalars of
``JOINT_PARAM_FIELDS``] is an input port, signals carry no ``j<i>_`` prefix, and the NN sizes N_h, N_c are
the same for every joint. So one generated function serves every joint; the caller passes joint i's
slice of the parameters.

| function | equations | inputs → outputs |
|---|---|---|
| ``torque_estimate`` | (2), (11), (13), (14) | meas → tau_F_hat |
| ``u1`` | (16), (21), (24), (32) | velocity (x2, tau_F_hat), ref → u1 |
| ``u2`` | (21), (50) | w_iv, sigma_iv, rise (e_iv, xi_lin, xi_sgn) → u2 |
| ``u3`` | (21), (51), (52), (64) | error (l), w_c → u3 |
| ``p_hat`` | (51), (52), (65) | error (l), w_c → p_hat |
| ``grad_sigma_c`` | (51), (52) | error (l) → grad_sigma_c |
| ``w_iv_update`` | (42) + A6 projection | w_iv, dsigma_iv, ident (xhat_dot, e_iv) → w_iv_next |
| ``w_c_update`` | (26), (51), (52), (57) | w_c, critic (l, ldot, u_U, p_U) → w_c_next |
| ``w_a_update`` | (51), (52), (61), (64), (66), (67) | w_a, w_c, error (l) → w_a_next |
| ``w_p_update`` | (51), (52), (62), (65), (66), (68) | w_p, w_c, error (l) → w_p_next |

The update laws return the forward-Euler next value at T, exactly as ``step`` does.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import sympy as sp

from mrm_codegen.symbolic import control_law, critic, identifier
from mrm_codegen.symbolic.blocks import (
    critic_features,
    critic_weight_step,
    euler_step,
    input_gain,
    model_compensation,
    value_gradient,
    velocity_error,
)
from mrm_codegen.symbolic.blocks import torque_estimate as torque_estimate_block
from mrm_codegen.symbolic.ir import Builder, Function, Port
from mrm_codegen.symbolic.layout import MEAS, REF, Structure, joint_param_layout
from mrm_codegen.symbolic.port_layout import Field, Layout

Expr = sp.Expr


def _jparams() -> tuple[Port, dict[str, Expr]]:
    port, shared, _ = joint_param_layout().symbols()
    return port, shared  # type: ignore[return-value]  # jparams has scalar fields only


def _scalars(fields: Sequence[tuple[str, str, str]]) -> tuple[Field, ...]:
    return tuple(Field(name, unit, meaning) for name, unit, meaning in fields)


def _port(name: str, desc: str, fields: Sequence[tuple[str, str, str]]) -> tuple[Port, dict[str, Expr]]:
    """An input port of one joint's scalars (no ``j<i>_`` prefix: the components are joint-independent)."""
    port, values, _ = Layout(name, desc, _scalars(fields)).symbols()
    return port, values  # type: ignore[return-value]  # scalar fields only


def _vector_layout(name: str, desc: str, size: int, unit: str, meaning: str) -> Layout:
    return Layout(name, desc, (Field(name, unit, meaning, size, vector=True),))


def _vector(name: str, desc: str, size: int, unit: str, meaning: str) -> tuple[Port, list[Expr]]:
    """An input port that is one vector field, elements ``<name>_<k>``."""
    port, values, _ = _vector_layout(name, desc, size, unit, meaning).symbols()
    return port, values[name]  # type: ignore[return-value]  # a vector field


def _start(jp: Port) -> Builder:
    b = Builder()
    b.parameters(jp)
    return b


def _out(name: str, desc: str, signal: str, unit: str, meaning: str, value: Expr) -> Port:
    return Layout(name, desc, (Field(signal, unit, meaning),)).bind({signal: value}, [])


def _out_vector(name: str, desc: str, size: int, unit: str, meaning: str, values: list[Expr]) -> Port:
    return _vector_layout(name, desc, size, unit, meaning).bind({name: values}, [], indexed=True)


def _error_port() -> tuple[Port, Expr]:
    port, v = _port("error", "filtered error of this joint", [("l", "rad/s", "filtered error l_i (24)")])
    return port, v["l"]


def _critic_port(st: Structure) -> tuple[Port, list[Expr]]:
    return _vector("w_c", "critic weights of this joint", st.n_hidden_c, "1", "critic weights (57)")


def torque_estimate(st: Structure) -> Function:
    jp, P = _jparams()
    meas, m = _port("meas", "this joint's measurements", list(MEAS))
    b = _start(jp)
    tau_F = torque_estimate_block(b, st, "", P, m, name="tau_F")
    out = _out("torque", "joint torque estimate", "tau_F_hat", "Nm", "joint torque estimate (13)", tau_F)
    return b.function("torque_estimate", "joint torque estimate from the two encoders and the motor torque (13)",
                      ("(2)", "(11)", "(13)", "(14)"), (meas, jp), (out,))


def u1(st: Structure) -> Function:
    jp, P = _jparams()
    vel, v = _port("velocity", "this joint's velocity estimate and joint torque estimate",
                   [("x2", "rad/s", "velocity estimate x_i2 (docs/plant.md §6)"),
                    ("tau_F_hat", "Nm", "joint torque estimate (13)")])
    ref, r = _port("ref", "this joint's reference sample", list(REF))
    b = _start(jp)
    B = input_gain(b, "", P)
    edot = velocity_error(b, "", v["x2"], r["qd_d"])
    _, u = model_compensation(b, st, "", P, v["x2"], v["tau_F_hat"], B, r["qdd_d"], edot, name="u_i1")
    out = _out("u1", "model compensation", "u1", "Nm", "model compensation u_i1 (32)", u)
    return b.function("u1", "model compensation u_i1 (32)", ("(16)", "(21)", "(24)", "(32)"), (vel, ref, jp), (out,))


def u2(st: Structure) -> Function:
    jp, P = _jparams()
    w, wv = _vector("w_iv", "identifier weights of this joint", st.n_hidden_id, "rad/s^2", "identifier weights (42)")
    s, sv = _vector("sigma_iv", "identifier activations sigma_iv (34)", st.n_hidden_id, "1",
                    "identifier Gaussian activation (34)")
    rise, rv = _port("rise", "identifier error and RISE integrals",
                     [("e_iv", "rad/s", "identifier error (37)"),
                      ("xi_lin", "rad/s^2", "RISE integral, linear part (38)"),
                      ("xi_sgn", "rad/s^2", "RISE integral, sgn part (38)")])
    b = _start(jp)
    B = input_gain(b, "", P)
    nn = b.let("nn_iv", identifier.nn_output(wv, sv), "(36)", "identifier NN output")
    u = b.let("u_i2", control_law.learning_compensation(nn, rv["e_iv"], rv["xi_lin"], rv["xi_sgn"], P["alpha_iv"],
                                                        B, st.u2_sgn),
              "(50)", f"learning compensation u_i2 (E4 u2_sgn={st.u2_sgn})")
    out = _out("u2", "learning compensation", "u2", "Nm", "learning compensation u_i2 (50)", u)
    return b.function("u2", "learning compensation u_i2 (50)", ("(21)", "(36)", "(50)"), (w, s, rise, jp), (out,))


def _value_gradient(b: Builder, st: Structure, P: dict[str, Expr], l: Expr, wc: list[Expr]) -> Expr:
    _, nabla = critic_features(b, st, "", P, l)
    return value_gradient(b, "", wc, nabla)


def u3(st: Structure) -> Function:
    jp, P = _jparams()
    err, l = _error_port()
    wcp, wc = _critic_port(st)
    b = _start(jp)
    B = input_gain(b, "", P)
    gJ = _value_gradient(b, st, P, l, wc)
    u = b.let("u_i3", control_law.zero_sum_control(gJ, P["R"], B), "(64)", "zero-sum control")
    out = _out("u3", "zero-sum control", "u3", "Nm", "zero-sum control u_i3 (64)", u)
    return b.function("u3", "zero-sum control u_i3 (64) from the critic", ("(21)", "(51)", "(52)", "(64)"),
                      (err, wcp, jp), (out,))


def p_hat(st: Structure) -> Function:
    jp, P = _jparams()
    err, l = _error_port()
    wcp, wc = _critic_port(st)
    b = _start(jp)
    gJ = _value_gradient(b, st, P, l, wc)
    p = b.let("p_i", control_law.worst_case_disturbance(gJ, P["gamma_p"]), "(65)", "worst-case p")
    out = _out("p_hat", "worst-case disturbance", "p_hat", "rad/s^2", "worst-case disturbance p_i (65)", p)
    return b.function("p_hat", "worst-case disturbance p_i (65) from the critic", ("(51)", "(52)", "(65)"),
                      (err, wcp, jp), (out,))


def grad_sigma_c(st: Structure) -> Function:
    jp, P = _jparams()
    err, l = _error_port()
    b = _start(jp)
    _, nabla = critic_features(b, st, "", P, l)
    out = _out_vector("grad_sigma_c", "gradient of the critic basis at l", st.n_hidden_c, "s/rad",
                      "nabla sigma_c(l) (52)", nabla)
    return b.function("grad_sigma_c", "gradient of the critic basis, by differentiation of (51)", ("(51)", "(52)"),
                      (err, jp), (out,))


def w_iv_update(st: Structure) -> Function:
    jp, P = _jparams()
    w, wv = _vector("w_iv", "identifier weights of this joint", st.n_hidden_id, "rad/s^2", "identifier weights (42)")
    d, dv = _vector("dsigma_iv", "sigma'_iv = d sigma_iv / d xhat_iv", st.n_hidden_id, "s/rad",
                    "derivative of the identifier activation (42)")
    ident, iv = _port("ident", "identifier rate and error",
                      [("xhat_dot", "rad/s^2", "identifier rate (36)"), ("e_iv", "rad/s", "identifier error (37)")])
    b = _start(jp)
    rate = identifier.identifier_weight_rate(P["P_v"], dv, iv["xhat_dot"], iv["e_iv"])
    step = b.let_vector("w_iv_euler", euler_step(wv, rate, P["T"]), "(42)", "identifier weight Euler step")
    nxt = identifier.ball_projection(step, P["W_bar"])
    out = _out_vector("w_iv_next", "identifier weights at the next sample", st.n_hidden_id, "rad/s^2",
                      "identifier weights (42)", nxt)
    return b.function("w_iv_update", "identifier weight update (42), Euler step and ball projection (A6)", ("(42)",),
                      (w, d, ident, jp), (out,))


def w_c_update(st: Structure) -> Function:
    jp, P = _jparams()
    wcp, wc = _critic_port(st)
    crit, cv = _port("critic", "filtered error, its rate, and the u, p of the utility (26)",
                     [("l", "rad/s", "filtered error l_i (24)"),
                      ("ldot", "rad/s^2", "l-dot in the critic regressor (A9)"),
                      ("u_U", "Nm", "torque in the utility (26) (A10)"),
                      ("p_U", "rad/s^2", "disturbance in the utility (26) (A11)")])
    b = _start(jp)
    _, nabla = critic_features(b, st, "", P, cv["l"])
    _, nxt = critic_weight_step(b, "", nabla, cv["ldot"], wc,
                                critic.utility(cv["l"], cv["u_U"], cv["p_U"], P["Q"], P["R"], P["gamma_p"]),
                                "utility", P["alpha_c"], P["T"])
    out = _out_vector("w_c_next", "critic weights at the next sample", st.n_hidden_c, "1", "critic weights (57)", nxt)
    return b.function("w_c_update", "critic weight update (57), Euler step", ("(26)", "(51)", "(52)", "(57)"),
                      (wcp, crit, jp), (out,))


def _actor_update(st: Structure, name: str, which: str) -> Function:
    jp, P = _jparams()
    unit = "Nm" if which == "u" else "rad/s^2"
    eq = "(67)" if which == "u" else "(68)"
    wap, wa = _vector(f"w_{which if which == 'p' else 'a'}", f"{which}-actor weights of this joint", st.n_hidden_c,
                      unit, f"{which}-actor weights {eq}")
    wcp, wc = _critic_port(st)
    err, l = _error_port()
    b = _start(jp)
    sigma, nabla = critic_features(b, st, "", P, l)
    gJ = value_gradient(b, "", wc, nabla)
    if which == "u":
        B = input_gain(b, "", P)
        target = b.let("u3_critic", control_law.zero_sum_control(gJ, P["R"], B), "(64)", "zero-sum control")
        e = b.let("e_a", critic.actor_u_error(wa, sigma, target), "(66)", "u-actor error")
        rate = critic.actor_weight_rate(sigma, e, P["alpha_a"])
        eqs: tuple[str, ...] = ("(21)", "(51)", "(52)", "(61)", "(64)", "(66)", "(67)")
    else:
        target = b.let("p_critic", control_law.worst_case_disturbance(gJ, P["gamma_p"]), "(65)", "worst-case p")
        e = b.let("e_p", critic.actor_p_error(wa, sigma, target), "(66)", "p-actor error")
        rate = critic.actor_weight_rate(sigma, e, P["alpha_p"])
        eqs = ("(51)", "(52)", "(62)", "(65)", "(66)", "(68)")
    nxt = euler_step(wa, rate, P["T"])
    out = _out_vector(f"{wap.name}_next", f"{which}-actor weights at the next sample", st.n_hidden_c, unit,
                      f"{which}-actor weights {eq}", nxt)
    return b.function(name, f"{which}-actor weight update {eq}, Euler step", eqs, (wap, wcp, err, jp), (out,))


def w_a_update(st: Structure) -> Function:
    return _actor_update(st, "w_a_update", "u")


def w_p_update(st: Structure) -> Function:
    return _actor_update(st, "w_p_update", "p")


#: the component builders in the order they are generated and listed in the manifest
COMPONENTS: tuple[Callable[[Structure], Function], ...] = (
    torque_estimate, u1, u2, u3, p_hat, grad_sigma_c, w_iv_update, w_c_update, w_a_update, w_p_update,
)


def build_components(st: Structure) -> list[Function]:
    return [make(st) for make in COMPONENTS]
