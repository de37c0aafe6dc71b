"""Theorem 1 (identifier): α_iv > m_iv6 and γ_iv > m_iv5/β_iv, with m_iv5, m_iv6 certified (docs/conditions.md §1).

From M̃_iv3 = −½ w̃ᵀσ' ė_iv and |ė|² ≤ 2l² + 2β²e² (docs/conditions.md §1):

    m_iv6 = W̃ S',  m_iv5 = β_iv² W̃ S',  W̃ = 2 W̄ (projection radius, A6),
    S' = sup ‖∂σ_iv/∂x̂_iv‖₂ over the inputs the identifier sees.

S' is enclosed by branch and bound in ball arithmetic on the σ'_iv expressions *of the step IR*
(the same expressions the code computes), over the exact domain of the inputs: the reference part of
x̂_v on the spec's sine reference at every phase φ ∈ [0, 2π] (E23, A2) and the identifier-state input
x̂_iv ∈ ℝ (no invariance assumption). ℝ is covered by a box |x̂_iv − centres| ≤ 8√β_v·s and two tails
bounded with the (34) form |∂σ_j/∂x̂| ≤ 2|d_j|/(β_v s) e^{−d_j²/β_v}, d_j the normalised distance to
centre j, decreasing for |d_j| ≥ √(β_v/2).

The enclosure [S'_lo, S'_hi] decides each condition: PROVED if it holds with S'_hi, DISPROVED if it
fails even with S'_lo (no bound of the W̃S' form can satisfy it), UNKNOWN in between.
"""

from __future__ import annotations

import dataclasses
import functools
import heapq
import itertools
import json
import math
from dataclasses import dataclass, field

import sympy as sp
from flint import arb

from mrm_codegen.backends.toolchain import cached_text
from mrm_codegen.verify.ball import compile_program, precision, to_arb
from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.verdict import (
    Condition,
    Verdict,
    decide_ball,
    lower,
    relative_margin,
    upper,
)

PHASE = sp.Symbol("phi", real=True)
TAIL_WIDTHS = 8  # the interior box reaches 8 √β_v beyond the outermost centres
PREC = 96


@dataclass
class DerivativeBound:
    """Certified enclosure of S'² = sup ‖σ'_iv‖² for one joint, and what it took."""

    joint: int
    sq_lower: arb
    sq_upper: arb
    argmax: tuple[float, float]  #: (phase [rad], x̂_iv [rad/s]) of the best point found
    boxes: int
    converged: bool
    z_box: tuple[float, float]
    tail_sq_upper: arb
    n_hidden: int
    notes: list[str] = field(default_factory=list)

    @property
    def lower(self) -> arb:
        return self.sq_lower.sqrt()

    @property
    def upper(self) -> arb:
        return self.sq_upper.sqrt()


#: the tunable parameters each condition here reads (mrm_codegen/verify/dependence.py): T1a α_iv > 2 W̄ S',
#: T1b γ_iv > β_iv 2 W̄ S'; S' is a function of the basis and the reference (its enclosure is gain-independent)
READS: dict[str, frozenset[str]] = {
    "T1a": frozenset({"alpha_iv", "W_bar"}),
    "T1b": frozenset({"beta_iv", "gamma_iv", "W_bar"}),
}


def _nn_input_symbol(model: ControllerModel, i: int) -> tuple[sp.Symbol, frozenset[sp.Symbol]]:
    """The value σ_iv is evaluated at (A3) and the intermediates to stop inlining at."""
    st = model.structure
    J = f"j{i + 1}_"
    if st.id_nn_input == "estimated":
        return model.input_symbol("state", J + "xhat_iv"), frozenset()
    x = model.intermediate(J + ("x2" if st.identifier_state == "velocity" else "l"))
    return x, frozenset({x})


def sigma_prime_expressions(model: ControllerModel, i: int) -> tuple[list[sp.Expr], sp.Symbol]:
    """σ'_iv of joint i from the step IR as functions of (φ, z), z the identifier-state input."""
    z, stop = _nn_input_symbol(model, i)
    subs = {**model.param_substitution(), **model.reference_substitution(PHASE)}
    out = []
    for k in range(model.structure.n_hidden_id):
        e = model.inline(model.intermediate(f"j{i + 1}_dsigma_iv_{k}"), stop).xreplace(subs)
        extra = e.free_symbols - {PHASE, z}
        if extra:
            raise ValueError(f"sigma'_iv[{k}] of joint {i + 1} depends on {sorted(map(str, extra))}")
        out.append(e)
    return out, z


def _gaussian_layout(model: ControllerModel, i: int) -> tuple[float, float, list[float]]:
    """(β_v, s, centres c_j of the identifier-state coordinate, normalised) from the parameter vector."""
    d = model.structure.id_input_dim(i)
    s = model.param(i, f"id_scale_{d - 1}")
    centres = [model.param(i, f"id_c{k}_{d - 1}") for k in range(model.structure.n_hidden_id)]
    return model.param(i, "id_width"), s, centres


def _tail_sq_bound(beta: float, s: float, centres: list[float], z_lo: float, z_hi: float) -> arb:
    """Σ_j sup_{z outside [z_lo, z_hi]} (∂σ_j/∂z)² from the (34) form (all other factors ≤ 1)."""
    b, sa = to_arb(beta), to_arb(s)
    worst = arb(0)
    for edge in (z_lo, z_hi):
        total = arb(0)
        for c in centres:
            dist = abs(to_arb(edge) / sa - to_arb(c))
            total += (2 * dist / (b * sa) * (-(dist * dist) / b).exp()) ** 2
        worst = arb.max(worst, total)
    return worst


def _ball(lo: float, hi: float) -> arb:
    return to_arb(lo).union(to_arb(hi))


class _Objective:
    """f = ‖σ'‖² and its gradient as one ball program; box enclosures (naive ∩ mean-value form)."""

    def __init__(self, exprs: list[sp.Expr], z: sp.Symbol) -> None:
        f = sum((e**2 for e in exprs), sp.Integer(0))
        syms = [PHASE, z]
        self.f = compile_program([f], syms)
        self.fg = compile_program([f, *(sp.diff(f, v) for v in syms)], syms)

    def point(self, phi: float, z: float) -> arb:
        return self.f(to_arb(phi), to_arb(z))[0]

    def box(self, box: tuple[float, float, float, float]) -> tuple[arb, arb, list[float]]:
        """(upper bound of f over the box, f at the midpoint, split weights |∂f/∂x_k|·width_k)."""
        p0, p1, z0, z1 = box
        P, Z = _ball(p0, p1), _ball(z0, z1)
        pm, zm = to_arb((p0 + p1) / 2), to_arb((z0 + z1) / 2)
        fm = self.f(pm, zm)[0]
        naive, gp, gz = self.fg(P, Z)
        mv = fm + gp * (P - pm) + gz * (Z - zm)
        up = arb.min(naive.upper(), mv.upper()) if mv.is_finite() else naive.upper()
        weights = [float(abs(gp).upper()) * (p1 - p0), float(abs(gz).upper()) * (z1 - z0)]
        return up, fm, weights


def identifier_derivative_bound(model: ControllerModel, i: int, rel_tol: float = 1e-10,
                                max_boxes: int = 40000) -> DerivativeBound:
    """Enclose S'² for joint ``i`` (0-based) to a relative width ``rel_tol`` (or ``max_boxes`` boxes)."""
    with precision(PREC):
        exprs, z = sigma_prime_expressions(model, i)
    beta, s, centres = _gaussian_layout(model, i)
    b = _stored_enclosure(tuple(exprs), z, beta, s, tuple(centres), rel_tol, max_boxes)
    return dataclasses.replace(b, joint=i + 1, n_hidden=model.structure.n_hidden_id, notes=list(b.notes))


@functools.lru_cache(maxsize=64)
def _stored_enclosure(exprs: tuple[sp.Expr, ...], z: sp.Symbol, beta: float, s: float, centres: tuple[float, ...],
                      rel_tol: float, max_boxes: int) -> DerivativeBound:
    """:func:`_enclose`, kept in the tool's cache folder (``backends.toolchain.cached_text``) under its arguments
    and the package's sources, so a new process (a tune worker, the verify after a tune, another test) reads
    the enclosure instead of repeating the branch and bound. The stored form is exact (the endpoints' binary
    mantissa and exponent), and a fresh result goes through the same form, so a report does not depend on
    whether the enclosure was computed or read."""
    key = json.dumps([[sp.srepr(e) for e in exprs], sp.srepr(z), repr(beta), repr(s), [repr(c) for c in centres],
                      repr(rel_tol), max_boxes, PREC, TAIL_WIDTHS])

    def build() -> str:
        b = _enclose(exprs, z, beta, s, centres, rel_tol, max_boxes)
        if not all(x.is_finite() for x in (b.sq_lower, b.sq_upper, b.tail_sq_upper)):
            raise _NotStored(b)  # an infinite bound has no exact stored form; it is recomputed when asked for
        return _bound_json(b)

    try:
        return _bound_from_json(cached_text("theorem1-bnb", key, build))
    except _NotStored as exc:
        return exc.bound


class _NotStored(Exception):
    def __init__(self, bound: DerivativeBound) -> None:
        super().__init__("a non-finite enclosure")
        self.bound = bound


def _exact(x: arb) -> list[int]:
    """(mantissa, exponent) of an exact ball (radius 0): x = m·2^e."""
    if x.rad() != 0:
        raise ValueError(f"not an exact value: {x}")
    m, e = x.mid().man_exp()
    return [int(m), int(e)]


def _from_exact(me: list[int]) -> arb:
    with precision(PREC):
        return arb(me[0]) * arb(2) ** me[1]


def _bound_json(b: DerivativeBound) -> str:
    return json.dumps({"sq_lower": _exact(b.sq_lower), "sq_upper": _exact(b.sq_upper), "argmax": list(b.argmax),
                       "boxes": b.boxes, "converged": b.converged, "z_box": list(b.z_box),
                       "tail_sq_upper": _exact(b.tail_sq_upper.upper()), "n_hidden": b.n_hidden, "notes": b.notes})


def _bound_from_json(text: str) -> DerivativeBound:
    d = json.loads(text)
    return DerivativeBound(0, _from_exact(d["sq_lower"]), _from_exact(d["sq_upper"]), tuple(d["argmax"]),
                           d["boxes"], d["converged"], tuple(d["z_box"]), _from_exact(d["tail_sq_upper"]),
                           d["n_hidden"], list(d["notes"]))


def _enclose(exprs: tuple[sp.Expr, ...], z: sp.Symbol, beta: float, s: float, centres: tuple[float, ...],
             rel_tol: float, max_boxes: int) -> DerivativeBound:
    """The branch and bound of :func:`identifier_derivative_bound`, a pure function of the σ'_iv expressions
    (the parameters substituted) and the Gaussian layout: a joint, spec or tune candidate with the same
    expressions (the searched gains W̄, α_iv, β_iv, γ_iv do not enter them) has the same enclosure."""
    with precision(PREC):
        obj = _Objective(list(exprs), z)
        reach = TAIL_WIDTHS * math.sqrt(beta)
        z_lo, z_hi = s * (min(centres) - reach), s * (max(centres) + reach)
        tail = _tail_sq_bound(beta, s, centres, z_lo, z_hi)
        two_pi = 2 * math.pi
        n_phi, n_z = 16, 24
        counter = itertools.count()
        heap: list[tuple[float, int, tuple[float, float, float, float], arb, list[float]]] = []
        best = arb(0)
        best_at = (0.0, 0.0)
        boxes = 0

        def push(box: tuple[float, float, float, float]) -> None:
            nonlocal best, best_at, boxes
            boxes += 1
            up, fm, weights = obj.box(box)
            if fm.lower() > best.lower():
                best, best_at = fm, ((box[0] + box[1]) / 2, (box[2] + box[3]) / 2)
            if up >= best.lower():
                heapq.heappush(heap, (-upper(up), next(counter), box, up, weights))

        # φ covers [0, 2π] with float endpoints; the last box reaches past 2π (periodic, so no gap)
        phis = [two_pi * k / n_phi for k in range(n_phi)] + [math.nextafter(two_pi, 7.0)]
        zs = [z_lo + (z_hi - z_lo) * k / n_z for k in range(n_z + 1)]
        for a, b in itertools.pairwise(phis):
            for c, d in itertools.pairwise(zs):
                push((a, b, c, d))
        converged = False
        while heap:
            _, _, box, up, weights = heap[0]
            if up <= best.lower() * (1 + rel_tol):
                converged = True
                break
            if boxes >= max_boxes:
                break
            heapq.heappop(heap)
            if up < best.lower():
                continue
            p0, p1, z0, z1 = box
            # split the side with the larger first-order effect |∂f/∂x|·width
            if weights[0] >= weights[1]:
                m = (p0 + p1) / 2
                children = [(p0, m, z0, z1), (m, p1, z0, z1)]
            else:
                m = (z0 + z1) / 2
                children = [(p0, p1, z0, m), (p0, p1, m, z1)]
            for ch in children:
                push(ch)
        interior_up = heap[0][3] if heap else best
        sq_upper = arb.max(arb.max(interior_up, tail), best).upper()
        sq_lower = best.lower()
        return DerivativeBound(0, arb(sq_lower), arb(sq_upper), best_at, boxes, converged,
                               (z_lo, z_hi), tail, len(exprs))


# --------------------------------------------------------------------------------------------------


def theorem1_conditions(model: ControllerModel, bounds: list[DerivativeBound]) -> list[Condition]:
    """(T1a) α_iv > m_iv6 and (T1b) γ_iv > m_iv5/β_iv per joint."""
    out: list[Condition] = []
    g = model.spec.gains
    for b in bounds:
        i = b.joint - 1
        with precision(PREC):
            W_tilde = 2 * to_arb(g.W_bar[i])
            S_lo, S_hi = b.lower, b.upper
            m6 = (W_tilde * S_lo).union(W_tilde * S_hi)
            beta = to_arb(g.beta_iv[i])
            m5_over_beta = (beta * W_tilde * S_lo).union(beta * W_tilde * S_hi)
            alpha, gamma = to_arb(g.alpha_iv[i]), to_arb(g.gamma_iv[i])
            v_a, v_g = decide_ball(alpha, m6, ">"), decide_ball(gamma, m5_over_beta, ">")
        common = _assumptions(model, b)
        details = {
            "S_prime": [lower(S_lo), upper(S_hi)],
            "W_tilde": float(W_tilde),
            "argmax_phase_rad": b.argmax[0], "argmax_xhat_iv": b.argmax[1],
            "x_hat_box": list(b.z_box), "tail_bound_sq": upper(b.tail_sq_upper),
            "boxes": b.boxes, "bnb_converged": b.converged, "n_hidden": b.n_hidden,
        }
        m6_mid = 0.5 * (lower(m6) + upper(m6))
        split_a = _split(g.alpha_iv[i], upper(m6)) if v_a is Verdict.PROVED else None
        out.append(Condition(
            id=f"T1a[j{b.joint}]", equations=["Theorem 1", "(45)", "(A5)", "(A6)"],
            statement="alpha_iv > m_iv6 = W~ S', W~ = 2 W_bar, S' = sup ||d sigma_iv / d xhat_iv||",
            verdict=v_a, method="ball arithmetic (python-flint arb, branch and bound on the step IR's sigma'_iv)",
            margin=relative_margin(g.alpha_iv[i], m6_mid), assumptions=common, required=True, joint=b.joint,
            details={**details, "alpha_iv": g.alpha_iv[i], "m_iv6": [lower(m6), upper(m6)],
                     "split_alpha_iv1_alpha_iv2": split_a},
            remedy=None if v_a is Verdict.PROVED else
            f"alpha_iv > {upper(m6):.6g} (i.e. W_bar < {g.alpha_iv[i] / (2 * upper(S_hi)):.6g} at this basis)",
        ))
        m5b_mid = 0.5 * (lower(m5_over_beta) + upper(m5_over_beta))
        split_g = _split(g.gamma_iv[i], upper(m5_over_beta)) if v_g is Verdict.PROVED else None
        out.append(Condition(
            id=f"T1b[j{b.joint}]", equations=["Theorem 1", "(45)", "(A5)", "(A6)"],
            statement="gamma_iv > m_iv5 / beta_iv = beta_iv W~ S'",
            verdict=v_g, method="ball arithmetic (python-flint arb, branch and bound on the step IR's sigma'_iv)",
            margin=relative_margin(g.gamma_iv[i], m5b_mid), assumptions=common, required=True, joint=b.joint,
            details={**details, "gamma_iv": g.gamma_iv[i], "beta_iv": g.beta_iv[i],
                     "m_iv5_over_beta_iv": [lower(m5_over_beta), upper(m5_over_beta)],
                     "ratio_beta_W_S_over_gamma": [lower(m5_over_beta) / g.gamma_iv[i],
                                                   upper(m5_over_beta) / g.gamma_iv[i]],
                     "split_gamma_iv1_gamma_iv2": split_g},
            remedy=None if v_g is Verdict.PROVED else
            f"gamma_iv > {upper(m5_over_beta):.6g}, or W_bar < "
            f"{g.gamma_iv[i] / (2 * g.beta_iv[i] * upper(S_hi)):.6g} (projection radius) at this basis",
        ))
    return out


def _split(total: float, bound: float) -> list[float]:
    """A split total = part1 + part2 with part1 > bound and part2 > 0 (A5): halfway."""
    part2 = (total - bound) / 2
    return [total - part2, part2]


def _assumptions(model: ControllerModel, b: DerivativeBound) -> list[str]:
    st = model.structure
    return [
        "spec floats taken exactly (dyadic rationals); pi and the reference frequency enclosed in balls",
        "W~ = 2 W_bar: the ideal weights lie in the projection ball ||w_iv|| <= W_bar (A6, docs/conditions.md §1)",
        f"domain: reference part of x_v on the spec's sine reference at every phase (E23, A2 "
        f"'{st.id_reference_inputs}'), identifier input ({st.id_nn_input}, A3) anywhere in R",
        f"R covered by the box {b.z_box[0]:.4g}..{b.z_box[1]:.4g} rad/s plus Gaussian tails bounded "
        "from the (34) form",
        "m_iv5, m_iv6 as derived in docs/conditions.md §1 (the paper gives no derivation)",
        "the conditions apply to the split parts alpha_iv1, gamma_iv1 (E20); a split exists iff the "
        "totals satisfy them strictly",
    ]
