"""Numeric values of the ``params`` port from a spec: the generated initializer holds these.

Derived values are computed here, once, from the same symbolic source:
- identifier input normalisation and RBF centres at trajectory phases (A5);
- initial critic weights w_c0: zero (paper) or the least-squares "game" fit of ∇σ_cᵀw = 2 P l (A13),
  with the basis gradient differentiated from :func:`mrm_codegen.symbolic.basis.critic_basis`.

Every derived value is the same double on every machine (docs/reproducibility.md): the fit and the
transcendental functions are evaluated in :data:`FIT_DPS`-digit arithmetic (mpmath: software arithmetic, no
BLAS, no CPU-dependent libm) and rounded once to the nearest double.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import mpmath
import numpy as np
import sympy as sp

from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic import basis
from mrm_codegen.symbolic.layout import PERIOD, Structure, joint_param_fields, param_layout

#: derived per-joint scalars: the rule applied to the spec field's value (``friction_eps`` stands in for the
#: unused smoothing of the exact sgn, so it is 1 when the smoothing is 0 and the parameter stays > 0)
_DERIVED: dict[str, Callable[[float], float]] = {"friction_eps": lambda eps: eps if eps > 0 else 1.0}


def spec_fields() -> dict[str, str]:
    """The spec field each per-joint scalar of the layout (and T) is read from, by parameter name."""
    return {f.name: f.source for f in (PERIOD, *joint_param_fields())}


def spec_value(spec: Spec, path: str, i: int) -> float:
    """The value at dotted ``path`` of ``spec`` for joint ``i`` (0-based): a per-joint field's i-th entry."""
    v: object = spec
    for part in path.split("."):
        v = getattr(v, part)
    return v[i] if isinstance(v, tuple) else v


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
    fields = spec_fields()
    if name in fields:
        return fields[name], None
    head, _, base = name.partition("_")
    i = int(head[1:]) - 1
    if base in fields:
        return fields[base], i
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


def p_player_relative_change(R: float, B: float, gamma_p: float) -> float:
    """How much the p-player changes the scalar game's value: P/P₀ − 1 with P₀ = √(QR)/B the value without it
    (γ_p → ∞), = (1 − x)^(−1/2) − 1 with x = R/(B²γ_p²) (Q cancels; docs/conditions.md §4). The same relative
    change applies to the critic's initial weights and to û3's gain B²P/R; to first order it is x/2. Computed
    as expm1(−½ log1p(−x)), so that a tiny x keeps its digits."""
    x = R / (B * B * gamma_p * gamma_p)
    if not x < 1.0:
        raise ValueError("scalar game infeasible: gamma_p <= sqrt(R)/B")
    return math.expm1(-0.5 * math.log1p(-x))


#: decimal digits of the arithmetic the derived parameters are computed in before their one rounding to double
FIT_DPS = 50
#: the fit grid: 2·FIT_HALF + 1 equally spaced points on [−fit_range, fit_range], both ends included
FIT_HALF = 200


@functools.cache
def _critic_gradient(kind: str, n_hidden: int) -> Callable[..., list[Any]]:
    """∇σ_c(l; spacing, width) of :func:`~mrm_codegen.symbolic.basis.critic_basis`, differentiated by SymPy and
    evaluated by mpmath (at the working precision of the caller)."""
    l = sp.Symbol("l", real=True)
    spacing, width = sp.symbols("spacing width", positive=True)
    grads = basis.gradient(basis.critic_basis(l, kind, n_hidden, spacing, width), l)
    return sp.lambdify((l, spacing, width), grads, "mpmath")


def critic_game_weights(kind: str, n_hidden: int, scale: float, width: float, P: float, fit_range: float) -> np.ndarray:
    """Least-squares fit of ∇σ_c(l)ᵀ w = 2 P l on |l| ≤ fit_range (A13 "game" initialisation).

    The grid points l_k = fit_range·k/FIT_HALF (k = −FIT_HALF … FIT_HALF), the basis gradients and the
    least-squares solution (Householder QR, mpmath) are computed in FIT_DPS digits from the exact values of the
    doubles given, and each weight is rounded once: the result is a function of the inputs' bits only, not of
    the machine's BLAS/LAPACK kernel, thread count or libm (a LAPACK fit differed in the last digits between
    OpenBLAS kernels). The basis is well conditioned (κ ≈ 26 for the shipped specs), so the FIT_DPS-digit
    solution is the least-squares solution to far more digits than the one rounding keeps.

    The fit is a function of its arguments only, and about 0.3 s per joint: it is computed once per process for
    each distinct set (every :func:`param_values` call, i.e. every scenario of a sweep or a test, asks again)."""
    return np.array(_critic_game_fit(kind, n_hidden, scale, width, P, fit_range, FIT_DPS))


@functools.cache
def _critic_game_fit(kind: str, n_hidden: int, scale: float, width: float, P: float, fit_range: float,
                     dps: int) -> tuple[float, ...]:
    """:func:`critic_game_weights`' fit in ``dps`` digits (FIT_DPS when called, so that a change of it is another
    fit, not the cached one), as an immutable tuple (a cached array could be modified by a caller)."""
    grad = _critic_gradient(kind, n_hidden)
    with mpmath.workdps(dps):
        spacing, beta, step = mpmath.mpf(scale), mpmath.mpf(width), mpmath.mpf(fit_range) / FIT_HALF
        grid = [step * k for k in range(-FIT_HALF, FIT_HALF + 1)]
        A = mpmath.matrix([grad(x, spacing, beta) for x in grid])
        b = mpmath.matrix([2 * mpmath.mpf(P) * x for x in grid])
        w, _ = mpmath.qr_solve(A, b)
        return tuple(float(w[k]) for k in range(n_hidden))


def _phase_sin_cos(k: int, n: int) -> tuple[float, float]:
    """sin and cos of the phase 2πk/n, correctly rounded to double: computed in FIT_DPS digits, not by the
    machine's libm (whose FMA and SSE2 variants differ in the last bit for some arguments)."""
    with mpmath.workdps(FIT_DPS):
        ph = 2 * mpmath.pi * k / n
        return float(mpmath.sin(ph)), float(mpmath.cos(ph))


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
        sin_ph, cos_ph = _phase_sin_cos(k, st.n_hidden_id)
        c: list[float] = []
        for j in st.id_reference_joints(i):
            c += [ref.offset[j] + ref.amplitude[j] * sin_ph, ref.amplitude[j] * omega * cos_ph]
        # identifier state: ≈ own desired velocity (velocity state) or ≈ 0 (filtered-error state)
        c.append(ref.amplitude[i] * omega * cos_ph if st.identifier_state == "velocity" else 0.0)
        centres.append([v / s for v, s in zip(c, scales, strict=True)])
    return centres


def joint_param_values(spec: Spec, i: int) -> dict[str, float]:
    """Joint ``i``'s declared scalars (:data:`~mrm_codegen.symbolic.layout.JOINT_PARAM_FIELDS`) from their spec
    fields."""
    out = {}
    for f in joint_param_fields():
        v = spec_value(spec, f.source, i)
        out[f.name] = _DERIVED[f.name](v) if f.name in _DERIVED else v
    return out


def param_values(spec: Spec, ablations: tuple[str, ...] = ()) -> list[float]:
    """The ``params`` vector in the order of :func:`~mrm_codegen.symbolic.layout.param_layout`. With the
    ``p_player`` ablation (docs/baseline.md B3) the "game" critic initialisation (A13) is the HJB solution
    without the p-player, γ_ip → ∞ (as for the baseline): the same layout, only w_c0 differs."""
    st = Structure.from_spec(spec, ablations)
    joints = []
    for i in range(spec.n):
        jp: dict[str, Any] = dict(joint_param_values(spec, i))
        jp["id_scale"] = _identifier_scales(spec, st, i)
        for k, centre in enumerate(_identifier_centres(spec, st, i)):
            jp[f"id_c{k}"] = centre
        if st.critic_init == "game":
            B = 1.0 / (jp["motor_inertia"] * jp["gear"])
            try:
                P = scalar_game_value(jp["Q"], jp["R"], B,
                                      math.inf if "p_player" in st.ablations else jp["gamma_p"])
            except ValueError:
                raise InfeasibleGame(i, math.sqrt(jp["R"]) / B) from None
            jp["w_c0"] = list(critic_game_weights(st.critic_basis, st.n_hidden_c, jp["critic_scale"],
                                                  jp["critic_width"], P, spec.critic.fit_range))
        else:
            jp["w_c0"] = [0.0] * st.n_hidden_c
        joints.append(jp)
    return param_layout(st).vector({"T": spec_value(spec, PERIOD.source, 0)}, joints)
