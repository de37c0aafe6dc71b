"""Numeric values of the ``params`` port from a spec: the generated initializer holds these.

Derived values are computed here, once, from the same symbolic source:
- identifier input normalisation and RBF centres at trajectory phases (A5);
- initial critic weights w_c0: zero (paper) or the least-squares "game" fit of ∇σ_cᵀw = 2 P l (A13),
  with the basis gradient differentiated from :func:`mrm_codegen.symbolic.basis.critic_basis`.
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp

from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic import basis
from mrm_codegen.symbolic.layout import JOINT_PARAMS, Structure

#: the spec field each per-joint scalar parameter of :data:`JOINT_PARAMS` is read from
#: (``friction_eps``: ``interpretation.friction_sgn_smoothing``, or 1 when that is 0)
SPEC_FIELD: dict[str, str] = {
    **{k: f"model.{k}" for k in ("gear", "motor_inertia", "fb", "fc", "fs", "ftau", "c_F", "e_F10", "c_W",
                                 "e_W10", "tau_clamp", "u_max")},
    **{k: f"gains.{k}" for k in ("alpha_e", "alpha_iv", "beta_iv", "gamma_iv", "eta_iv1", "P_v", "W_bar",
                                 "alpha_c", "alpha_a", "alpha_p", "gamma_p")},
    "Q": "cost.Q", "R": "cost.R", "critic_scale": "critic.scale", "critic_width": "critic.width",
    "id_width": "identifier.width", "velocity_filter_hz": "controller.velocity_filter_hz",
    "ldot_filter_hz": "controller.ldot_filter_hz", "friction_eps": "interpretation.friction_sgn_smoothing",
    "T": "controller.sample_period",
}


class InfeasibleGame(ValueError):
    """The A13 "game" initialisation needs γ_ip > √R_i/B_i; joint ``joint`` (0-based) violates it."""

    def __init__(self, joint: int, threshold: float) -> None:
        self.joint = joint
        self.threshold = threshold
        super().__init__(f"scalar game infeasible at joint {joint + 1}: gamma_p <= sqrt(R)/B = {threshold:.6g}")


def parameter_source(name: str, st: Structure) -> tuple[str, int | None]:
    """(spec field, 0-based joint or None) a ``params`` element is computed from, for error messages.

    Derived elements name the field that sets them: an identifier input scale ``id_scale_k`` (|A_j| or
    |A_j| 2π/period, A5) the reference amplitude of the joint it scales."""
    if name in SPEC_FIELD:
        return SPEC_FIELD[name], None
    head, _, base = name.partition("_")
    i = int(head[1:]) - 1
    if base in SPEC_FIELD:
        return SPEC_FIELD[base], i
    if base.startswith("id_scale_"):
        k = int(base.removeprefix("id_scale_"))
        refs = st.id_reference_joints(i)
        return "reference.amplitude", refs[k // 2] if k < 2 * len(refs) else i
    if base.startswith("id_c"):
        return "reference.amplitude", i
    return "critic", None  # w_c0_k: the A13 fit of the critic basis


def scalar_game_value(Q: float, R: float, B: float, gamma_p: float) -> float:
    """P of J* = P l² for the reduced error system l̇ = B u3 + p (docs/conditions.md §4): P = √(Q/(B²/R − 1/γ²)).

    Exists iff γ_ip > √R/B (the L2-gain assumption after (25)).
    """
    den = B * B / R - 1.0 / (gamma_p * gamma_p)
    if not den > 0:
        raise ValueError("scalar game infeasible: gamma_p <= sqrt(R)/B")
    return math.sqrt(Q / den)


def critic_game_weights(kind: str, n_hidden: int, scale: float, width: float, P: float, fit_range: float) -> np.ndarray:
    """Least-squares fit of ∇σ_c(l)ᵀ w = 2 P l on |l| ≤ fit_range (A13 "game" initialisation)."""
    l = sp.Symbol("l", real=True)
    grads = basis.gradient(basis.critic_basis(l, kind, n_hidden, sp.Float(scale), sp.Float(width)), l)
    f = sp.lambdify(l, grads, "numpy")
    grid = np.linspace(-fit_range, fit_range, 401)
    A = np.array([np.broadcast_to(np.asarray(g, dtype=float), grid.shape) for g in f(grid)]).T
    w, *_ = np.linalg.lstsq(A, 2.0 * P * grid, rcond=None)
    return w


def _identifier_scales(spec: Spec, st: Structure, i: int) -> list[float]:
    """q_j by |A_j|, q̇_j by |A_j|ω (A5); the identifier state like its own joint's velocity."""
    omega = 2.0 * math.pi / spec.reference.period
    out: list[float] = []
    for j in st.id_reference_joints(i):
        a = abs(spec.reference.amplitude[j]) or 1.0
        out += [a, a * omega]
    a_i = abs(spec.reference.amplitude[i]) or 1.0
    out.append(a_i * omega)
    return out


def _identifier_centres(spec: Spec, st: Structure, i: int) -> list[list[float]]:
    """N_h centres at equally spaced phases of the reference, in normalised inputs (A5)."""
    ref = spec.reference
    omega = 2.0 * math.pi / ref.period
    scales = _identifier_scales(spec, st, i)
    centres = []
    for k in range(st.n_hidden_id):
        ph = 2.0 * math.pi * k / st.n_hidden_id
        c: list[float] = []
        for j in st.id_reference_joints(i):
            c += [ref.offset[j] + ref.amplitude[j] * math.sin(ph), ref.amplitude[j] * omega * math.cos(ph)]
        # identifier state: ≈ own desired velocity (velocity state) or ≈ 0 (filtered-error state)
        c.append(ref.amplitude[i] * omega * math.cos(ph) if st.identifier_state == "velocity" else 0.0)
        centres.append([v / s for v, s in zip(c, scales, strict=True)])
    return centres


def joint_param_values(spec: Spec, i: int) -> dict[str, float]:
    m, g, c, cr, ctl = spec.model, spec.gains, spec.cost, spec.critic, spec.controller
    eps = spec.interpretation.friction_sgn_smoothing
    return {
        "gear": m.gear[i], "motor_inertia": m.motor_inertia[i], "fb": m.fb[i], "fc": m.fc[i], "fs": m.fs[i],
        "ftau": m.ftau[i], "c_F": m.c_F[i], "e_F10": m.e_F10[i], "c_W": m.c_W[i], "e_W10": m.e_W10[i],
        "tau_clamp": m.tau_clamp[i], "u_max": m.u_max[i], "alpha_e": g.alpha_e[i], "alpha_iv": g.alpha_iv[i],
        "beta_iv": g.beta_iv[i], "gamma_iv": g.gamma_iv[i], "eta_iv1": g.eta_iv1[i], "P_v": g.P_v[i],
        "W_bar": g.W_bar[i], "alpha_c": g.alpha_c[i], "alpha_a": g.alpha_a[i], "alpha_p": g.alpha_p[i],
        "gamma_p": g.gamma_p[i], "Q": c.Q[i], "R": c.R[i], "critic_scale": cr.scale, "critic_width": cr.width,
        "id_width": spec.identifier.width, "velocity_filter_hz": ctl.velocity_filter_hz,
        "ldot_filter_hz": ctl.ldot_filter_hz, "friction_eps": eps if eps > 0 else 1.0,
    }


def param_values(spec: Spec) -> list[float]:
    """The ``params`` vector in the exact order of the port built by ``controller._param_port``."""
    st = Structure.from_spec(spec)
    values = [spec.controller.sample_period]
    for i in range(spec.n):
        jp = joint_param_values(spec, i)
        values += [jp[name] for name, _, _ in JOINT_PARAMS]
        values += _identifier_scales(spec, st, i)
        for centre in _identifier_centres(spec, st, i):
            values += centre
        if st.critic_init == "game":
            B = 1.0 / (jp["motor_inertia"] * jp["gear"])
            try:
                P = scalar_game_value(jp["Q"], jp["R"], B, jp["gamma_p"])
            except ValueError:
                raise InfeasibleGame(i, math.sqrt(jp["R"]) / B) from None
            values += list(critic_game_weights(st.critic_basis, st.n_hidden_c, jp["critic_scale"],
                                               jp["critic_width"], P, spec.critic.fit_range))
        else:
            values += [0.0] * st.n_hidden_c
    return values
