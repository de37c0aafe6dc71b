"""Conditions on constants, decided in exact rational arithmetic (python-flint ``fmpq``).

Every spec float is taken exactly (a float is a dyadic rational; 0.1 means 3602879701896397/2⁵⁵), so
a comparison at the exact boundary is decided as written: equality fails a strict ``>`` and passes ``≥``.

* game feasibility γ_ip > √R_i/B_i (the L2-gain assumption after (25), docs/conditions.md §4), squared exactly;
* (C4) as printed and as corrected (E24), with the free constants ω chosen by the tool and shown;
* plant Properties 1–3 where they are statements about parameters (true plant vs the Table 1 ρ).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from flint import fmpq

from mrm_codegen.spec.schema import Spec
from mrm_codegen.verify.verdict import Condition, Verdict, decide_exact, exact, fmpq_to_float

EXACT = "exact rational arithmetic (python-flint fmpq)"
FLOATS_EXACT = "spec floats taken exactly as the binary rationals they are (no decimal rounding)"

#: the tunable parameters each required condition here reads (mrm_codegen/verify/dependence.py): the game
#: γ_ip > √R_i/B_i, (C4) with its ω's chosen from Q_i, R_i, γ_ip; Properties 1-3 are facts of the plant and its
#: bounds, whatever the gains
READS: dict[str, frozenset[str]] = {
    "game": frozenset({"gamma_p", "R"}),
    "C4-corrected": frozenset({"gamma_p", "Q", "R"}),
    "P1": frozenset(), "P2-axes": frozenset(), "P3-dic": frozenset(),
}

def input_gain_exact(spec: Spec, i: int) -> fmpq:
    """B_i = 1/(I_im γ_i) (21), exactly."""
    return 1 / (exact(spec.model.motor_inertia[i]) * exact(spec.model.gear[i]))


def _rel(lhs: fmpq, rhs: fmpq) -> float:
    """(lhs − rhs)/|rhs| as a float (≥ 0 holds)."""
    if rhs == 0:
        return 0.0 if lhs == 0 else math.copysign(math.inf, fmpq_to_float(lhs))
    return fmpq_to_float((lhs - rhs) / abs(rhs))


# --------------------------------------------------------------------------------------------------
# game feasibility


def game_feasibility(spec: Spec) -> list[Condition]:
    out = []
    for i in range(spec.n):
        g, R, B = exact(spec.gains.gamma_p[i]), exact(spec.cost.R[i]), input_gain_exact(spec, i)
        # γ > √R/B  ⟺  γ² B² > R  (all positive)
        verdict = decide_exact(g * g * B * B, R, ">")
        threshold = math.sqrt(fmpq_to_float(R)) / fmpq_to_float(B)
        out.append(Condition(
            id=f"game[j{i + 1}]", equations=["(23)", "(25)", "(27)", "(29)"],
            statement="gamma_ip > sqrt(R_i)/B_i (L2-gain assumption after (25): the scalar game value exists)",
            verdict=verdict, method=EXACT + ": gamma_ip^2 B_i^2 > R_i",
            margin=fmpq_to_float(g) / threshold - 1.0,
            assumptions=[FLOATS_EXACT, "B_i = 1/(I_im gamma_i) of (21)", "scalar Q_i, R_i (one joint, l_i scalar)"],
            required=True, joint=i + 1,
            details={"gamma_ip": spec.gains.gamma_p[i], "sqrt_R_over_B": threshold, "B_i": fmpq_to_float(B),
                     "R_i": spec.cost.R[i]},
            remedy=None if verdict is Verdict.PROVED else
            f"gamma_ip > {threshold:.17g} or R_i < {fmpq_to_float(g * g * B * B):.17g}",
        ))
    return out


# --------------------------------------------------------------------------------------------------
# (C4)


@dataclass(frozen=True)
class Omegas:
    """The free analysis constants of (C1): ω_il, ω_iR, ω_ip (positive scalars, ω_ip > ω_iR)."""

    l: fmpq
    R: fmpq
    p: fmpq

    def as_floats(self) -> dict[str, float]:
        return {"omega_il": fmpq_to_float(self.l), "omega_iR": fmpq_to_float(self.R),
                "omega_ip": fmpq_to_float(self.p)}

    def as_exact(self) -> dict[str, str]:
        return {"omega_il": str(self.l), "omega_iR": str(self.R), "omega_ip": str(self.p)}


def c4_lines(Q: fmpq, R: fmpq, B: fmpq, gamma: fmpq, w: Omegas, form: str) -> list[tuple[str, fmpq, fmpq, str]]:
    """(name, lhs, rhs, op) of each inequality of (C4) and of the sign constraints of (C1)."""
    r_rhs = w.l * B * B / w.R if form == "corrected" else w.l / (w.R * B * B)
    return [
        ("lambda_min(Q_i) >= 2 omega_il/omega_iR", Q, 2 * w.l / w.R, ">="),
        ("lambda_min(R_i) >= " + ("omega_il B_i^2/omega_iR" if form == "corrected" else "omega_il/(omega_iR B_i^2)"),
         R, r_rhs, ">="),
        ("omega_ip >= omega_iR + omega_il/gamma_ip^2", w.p, w.R + w.l / (gamma * gamma), ">="),
        ("omega_il > 0", w.l, fmpq(0), ">"),
        ("omega_iR > 0", w.R, fmpq(0), ">"),
        ("omega_ip > omega_iR (C1)", w.p, w.R, ">"),
    ]


def check_c4(Q: fmpq, R: fmpq, B: fmpq, gamma: fmpq, w: Omegas, form: str) -> tuple[Verdict, float, list[dict]]:
    """Decide (C4) for given ω's: PROVED iff every line holds exactly; the margin is the smallest
    relative slack (≥ 0 holds)."""
    lines = []
    ok = True
    margin = math.inf
    for name, lhs, rhs, op in c4_lines(Q, R, B, gamma, w, form):
        v = decide_exact(lhs, rhs, op)
        ok &= v is Verdict.PROVED
        m = _rel(lhs, rhs)
        margin = min(margin, m)
        lines.append({"line": name, "lhs": fmpq_to_float(lhs), "rhs": fmpq_to_float(rhs), "verdict": v.value})
    return (Verdict.PROVED if ok else Verdict.DISPROVED), margin, lines


def choose_omegas(Q: fmpq, R: fmpq, B: fmpq, gamma: fmpq, form: str) -> Omegas:
    """ω_iR = 1, ω_il = ½·min(Q/2, R/B²) (corrected) or ½·min(Q/2, R B²) (printed), ω_ip = 1 + 2ω_il/γ²:
    every line then holds with slack, for any Q, R, γ > 0 (docs/conditions.md §5: the conditions are vacuous)."""
    w_R = fmpq(1)
    r_cap = R / (B * B) if form == "corrected" else R * B * B
    w_l = min(Q / 2, r_cap) / 2
    return Omegas(w_l, w_R, w_R + 2 * w_l / (gamma * gamma))


def c4_conditions(spec: Spec) -> list[Condition]:
    out = []
    for form in ("printed", "corrected"):
        for i in range(spec.n):
            Q, R = exact(spec.cost.Q[i]), exact(spec.cost.R[i])
            B, g = input_gain_exact(spec, i), exact(spec.gains.gamma_p[i])
            w = choose_omegas(Q, R, B, g, form)
            verdict, margin, lines = check_c4(Q, R, B, g, w, form)
            corrected = form == "corrected"
            out.append(Condition(
                id=f"C4-{form}[j{i + 1}]",
                equations=["Theorem 3", "(C1)", "(C3)", "(C4)"] + (["E24"] if corrected else []),
                statement=("there exist omega_il, omega_iR > 0, omega_ip > omega_iR with " +
                           ("lambda_min(Q_i) >= 2w_l/w_R, lambda_min(R_i) >= w_l B_i^2/w_R, "
                            "w_p >= w_R + w_l/gamma_ip^2 (E24 corrected)" if corrected else
                            "lambda_min(Q_i) >= 2w_l/w_R, lambda_min(R_i) >= w_l/(w_R B_i^2), "
                            "w_p >= w_R + w_l/gamma_ip^2 (as printed)")),
                verdict=verdict, method=EXACT + "; omegas chosen by the tool: " + _omega_rule(form),
                margin=margin,
                assumptions=[FLOATS_EXACT, "Q_i, R_i scalars, so lambda_min is the value",
                             "vacuous: such omegas exist for any Q_i, R_i, gamma_ip > 0 (docs/conditions.md §5); the "
                             "derivation (C2)-(C3) has the defects listed in E24, so PROVED here says only that "
                             "the printed inequalities are satisfiable, not that Theorem 3 holds"],
                required=corrected, joint=i + 1,
                details={"omegas": w.as_floats(), "omegas_exact": w.as_exact(), "lines": lines},
                remedy=None if verdict is Verdict.PROVED else "Q_i, R_i, gamma_ip must be positive",
            ))
    return out


def _omega_rule(form: str) -> str:
    cap = "R_i/B_i^2" if form == "corrected" else "R_i B_i^2"
    return f"omega_iR = 1, omega_il = min(Q_i/2, {cap})/2, omega_ip = 1 + 2 omega_il/gamma_ip^2"


# --------------------------------------------------------------------------------------------------
# plant Properties 1-3 (the parts that are statements about parameters)


def _bound_margin(rho: fmpq, value: fmpq) -> float:
    """(ρ − |x|)/ρ for |x| ≤ ρ (≥ 0 holds; 1 means x = 0)."""
    if rho == 0:
        return 0.0 if value == 0 else -math.inf
    return fmpq_to_float((rho - abs(value)) / rho)


def property_conditions(spec: Spec) -> list[Condition]:
    out = []
    m, b, f = spec.model, spec.bounds, spec.plant.friction
    for i in range(spec.n):
        rows = []
        for name, est, true, rho in (("F~_1 = f_b - f^_b", m.fb, f.fb, b.rho_fb),
                                     ("F~_2 = f_c - f^_c", m.fc, f.fc, b.rho_fc),
                                     ("F~_3 = f_s - f^_s", m.fs, f.fs, b.rho_fs),
                                     ("F~_4 = f_tau - f^_tau", m.ftau, f.ftau, b.rho_ftau),
                                     ("|f_ip| <= a_p (plant ripple amplitude)", [0.0] * spec.n,
                                      f.position_amplitude, b.rho_fip)):
            d = exact(true[i]) - exact(est[i])
            r = exact(rho[i])
            rows.append((name, d, r, decide_exact(abs(d), r, "<=")))
        ok = all(v is Verdict.PROVED for *_, v in rows)
        out.append(Condition(
            id=f"P1[j{i + 1}]", equations=["Property 1", "(16)"],
            statement="|F~_il| <= rho_Fil (l = 1..4) and |f_ip| <= rho_fip for the plant's true friction",
            verdict=Verdict.PROVED if ok else Verdict.DISPROVED, method=EXACT,
            margin=min(_bound_margin(r, d) for _, d, r, _ in rows),
            assumptions=[FLOATS_EXACT, "the plant's f_ip = a_p sin(2 theta_m) tanh(v/v_s), so |f_ip| <= a_p "
                         "(mrm_codegen.plant.friction)", "rho_fip read as Nm (Table 1 prints no unit, E10)"],
            required=True, joint=i + 1,
            details={"rows": [{"term": n, "value": fmpq_to_float(d), "rho": fmpq_to_float(r), "verdict": v.value}
                              for n, d, r, v in rows]},
            remedy=None if ok else "; ".join(f"{n}: |{fmpq_to_float(d):.6g}| > rho = {fmpq_to_float(r):.6g}"
                                            for n, d, r, v in rows if v is not Verdict.PROVED),
        ))
    out.append(_property2_axes(spec))
    out += _property3_collision(spec)
    return out


def _dot(a: tuple[fmpq, ...], b: tuple[fmpq, ...]) -> fmpq:
    return sum((x * y for x, y in zip(a, b, strict=True)), fmpq(0))


def _cross(a: tuple[fmpq, ...], b: tuple[fmpq, ...]) -> tuple[fmpq, fmpq, fmpq]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _property2_axes(spec: Spec) -> Condition:
    """Property 2 on the unit axes ẑ = z/|z| (:mod:`mrm_codegen.spec.axes`), without rounding ẑ:
    |ẑ_m·ẑ_l| <= 1 ⇔ (z_m·z_l)² <= |z_m|²|z_l|² and |ẑ_m·(ẑ_k×ẑ_j)| <= 1 ⇔
    (z_m·(z_k×z_j))² <= |z_m|²|z_k|²|z_j|², in exact rationals. For nonzero vectors both hold by
    Cauchy–Schwarz (and |a×b| <= |a||b|), so the exact check confirms a theorem; the loader refuses zero
    axes, so a valid spec cannot violate it."""
    zl = [tuple(exact(x) for x in z) for z in spec.robot.z_link]
    zm = [tuple(exact(x) for x in z) for z in spec.robot.z_motor]
    rows = []  # (term, value v of the axes as given, |.|² product b): on the unit axes |v/√b| <= 1 ⇔ v² <= b
    for i in range(spec.n):
        for j in range(i):
            rows.append((f"|D_{j + 1}^{i + 1}| = |z_m{i + 1}' z_l{j + 1}|", _dot(zm[i], zl[j]),
                         _dot(zm[i], zm[i]) * _dot(zl[j], zl[j])))
            for k in range(j):
                rows.append((f"|Theta_{k + 1}{j + 1}^{i + 1}|", _dot(zm[i], _cross(zl[k], zl[j])),
                             _dot(zm[i], zm[i]) * _dot(zl[k], zl[k]) * _dot(zl[j], zl[j])))
    # a zero axis has no direction (no unit vector): the only way to fail, and only for specs built in code
    ok = all(b > 0 and v * v <= b for _, v, b in rows)
    # the value on the unit axes, v/√b, rounded once for the report (None where an axis is zero)
    cos = [(n, math.copysign(math.sqrt(fmpq_to_float(v * v / b)), fmpq_to_float(v)) if b > 0 else None)
           for n, v, b in rows]
    return Condition(
        id="P2-axes", equations=["Property 2", "(17)"],
        statement="|D_j^i| <= 1 and |Theta_kj^i| <= 1 for the spec's rotation axes (as unit vectors z/|z|)",
        verdict=Verdict.PROVED if ok else Verdict.DISPROVED,
        method=EXACT + " on squared quantities of the axes as given (no rounded normalisation)",
        margin=None if any(c is None for _, c in cos) else min((1.0 - abs(c) for _, c in cos), default=1.0),
        assumptions=[FLOATS_EXACT, "each axis means its direction z/|z| (the loader requires |z| = 1 within 1e-6 "
                     "and refuses zero vectors)",
                     "holds for any nonzero axes by Cauchy-Schwarz; the exact check confirms it for these",
                     "vacuous for n = 1 (no coupling terms)"],
        required=True, details={"rows": [{"term": n, "value": c} for n, c in cos]},
        remedy=None if ok else "give nonzero rotation axes",
    )


def _property3_collision(spec: Spec) -> list[Condition]:
    c = spec.plant.collisions
    out = []
    for i in range(spec.n):
        amp = exact(c.amplitude[1])
        if c.mode == "A":
            d_ic, how = amp, "mode A: d_ic is the motor-side pulse, |d_ic| <= max amplitude"
        elif c.mode == "B":
            d_ic = amp / exact(spec.model.gear[i])
            how = "mode B: link-side tau_ext, motor-side |d_ic| <= amplitude/gear (E11)"
        else:
            d_ic, how = fmpq(0), "mode none: no collisions"
        r = exact(spec.bounds.rho_dic[i])
        v = decide_exact(d_ic, r, "<=")
        out.append(Condition(
            id=f"P3-dic[j{i + 1}]", equations=["Property 3", "(19)"],
            statement="|d_ic| <= rho_dic for the simulated collision pulses",
            verdict=v, method=EXACT + " on the pulse amplitude range (half-sine pulses: |d| <= amplitude)",
            margin=_bound_margin(r, d_ic), assumptions=[FLOATS_EXACT, how], required=True, joint=i + 1,
            details={"max_abs_d_ic": fmpq_to_float(d_ic), "rho_dic": spec.bounds.rho_dic[i], "mode": c.mode},
            remedy=None if v is Verdict.PROVED else f"collision amplitude <= {fmpq_to_float(r):.6g} Nm (motor side)",
        ))
    return out
