"""The encoder-quantisation condition (docs/conditions.md §8): the link and motor encoders' quantisation errors,
as inputs of the linearised sampled-data loop of the rho condition, must not drive |u| past the torque left
after what the reference and gravity need; and the steady |ė| floor they imply, against the paper's bound.

The loop and both Jacobians (A = ∂z⁺/∂z, B = ∂z⁺/∂w with w the errors added to the encoder readings) are those
of :mod:`.linearisation` (CasADi AD, run in ball arithmetic); the certified peak-to-peak gains are
:mod:`.peak_gain`'s. The plant's encoders floor (docs/plant.md §5): the reading minus the truth lies in
(−LSB, 0], so a response h to one encoder contributes [−LSB·P, LSB·N] (P, N the sums of its positive and
negative parts); a rounding encoder would give ±LSB/2·(P + N).
"""

from __future__ import annotations

import decimal
import math
from dataclasses import dataclass

import numpy as np

from mrm_codegen.backends.pyfunc import compile_python
from mrm_codegen.plant import PlantStructure, build_gravity
from mrm_codegen.plant.parameters import mass_matrix, plant_param_values
from mrm_codegen.simulate.log import SimulationLog
from mrm_codegen.simulate.metrics import steady_mask
from mrm_codegen.simulate.report import PAPER_STEADY
from mrm_codegen.spec.schema import Spec
from mrm_codegen.verify.ball import Undecided
from mrm_codegen.verify.linearisation import LoopModel, joint_blocks
from mrm_codegen.verify.peak_gain import PeakGain, peak_gains
from mrm_codegen.verify.sampled_loop import FROZEN_NOTE
from mrm_codegen.verify.verdict import Condition, Verdict

EQUATIONS = ["I3", "(24)", "(13)", "(32)", "(36)-(38)", "(50)", "(64)", "(71)", "docs/plant.md §5"]
#: the tunable parameters the condition here reads (mrm_codegen/verify/dependence.py): those of rho's loop
#: (:data:`.sampled_loop.READS`), whose responses to the encoder errors it bounds
READS: dict[str, frozenset[str]] = {
    "Q": frozenset({"alpha_e", "alpha_iv", "beta_iv", "gamma_iv", "gamma_p", "Q", "R"}),
}

#: phases per reference period at which the torque the reference and gravity need is evaluated
NEED_PHASES = 256
#: the largest link_bits / motor_lines the spec validation accepts (mrm_codegen/spec/schema.py Sensors)
MAX_LINK_BITS, MAX_MOTOR_LINES = 32, 100000


def encoder_lsbs(spec: Spec) -> tuple[float, float]:
    """(link LSB [rad], motor LSB [rad at the motor]) as the plant quantises (mrm_codegen/plant/parameters.py)."""
    s = spec.plant.sensors
    return 2.0 * math.pi / 2**s.link_bits, 2.0 * math.pi / (s.motor_lines * s.quadrature)


def needed_torque(spec: Spec, phases: int = NEED_PHASES) -> list[float]:
    """u_need,i: the motor torque that holds the arm on the reference, max over ``phases`` phases of the sine (E23)
    of |(M(q_d) q̈_d + G(q_d))_i| / γ_i + I_m γ_i |q̈_d,i| (the plant's own M and G), plus the true friction's
    bound at the link velocity |F| ≤ f_b max|q̇_d| + max(f_c, f_s) + a_p (mrm_codegen/plant/friction.py).
    Coriolis/centrifugal terms are left out (∝ q̇_d², docs/conditions.md §8)."""
    n, r = spec.n, spec.reference
    pv = np.array(plant_param_values(spec))
    ps = PlantStructure(n, "P0")
    grav = compile_python(build_gravity(ps))
    names = ps.state_names()
    omega = 2.0 * math.pi / r.period
    need = [0.0] * n
    f = spec.plant.friction
    for k in range(phases):
        phi = 2.0 * math.pi * k / phases
        q = [r.offset[i] + r.amplitude[i] * math.sin(phi) for i in range(n)]
        qdd = np.array([-r.amplitude[i] * omega**2 * math.sin(phi) for i in range(n)])
        x = np.zeros(len(names))
        for i in range(n):
            x[names.index(f"j{i + 1}_q")] = q[i]
        G = np.asarray(grav(x, pv)[0], dtype=float)
        tau = mass_matrix(n, q, list(pv)) @ qdd + G
        for i in range(n):
            gear = spec.model.gear[i]
            need[i] = max(need[i], abs(tau[i]) / gear + spec.model.motor_inertia[i] * gear * abs(qdd[i]))
    for i in range(n):
        need[i] += (f.fb[i] * abs(r.amplitude[i]) * omega + max(f.fc[i], f.fs[i]) + f.position_amplitude[i])
    return [float(v) for v in need]


@dataclass
class EncoderResponse:
    """One output's certified gains from the link encoders and from the motor encoders (summed over joints)."""

    link: tuple[float, float]    #: (P, N) of the link-encoder responses, upper bounds
    motor: tuple[float, float]
    link_lower: tuple[float, float]
    motor_lower: tuple[float, float]
    steps: int

    def bound(self, lq: float, lm: float, lower: bool = False) -> float:
        """max |y| over encoder errors in (−LSB, 0]: max(lq P_q + lm P_m, lq N_q + lm N_m), rounded outward
        (:func:`outward`: the float products' roundings are far inside it)."""
        (Pq, Nq), (Pm, Nm) = (self.link_lower, self.motor_lower) if lower else (self.link, self.motor)
        return outward(max(lq * Pq + lm * Pm, lq * Nq + lm * Nm), not lower)


#: significant digits the certified gains are kept with, rounded outward: the float basis V comes from LAPACK,
#: whose last bits differ between machines; the certified sums move with V only far below this (the tail and
#: rounding terms), so the rounded values, the verdicts and the report are the same on every machine
GAIN_DIGITS = 7


def outward(x: float, up: bool, digits: int = GAIN_DIGITS) -> float:
    """x rounded to ``digits`` significant decimal digits away from the certified side: up for an upper bound,
    down for a lower bound (the float nearest that decimal, moved one ulp further if it fell inside)."""
    if x == 0.0 or not math.isfinite(x):
        return x
    with decimal.localcontext() as c:
        c.prec = digits
        c.rounding = decimal.ROUND_CEILING if up else decimal.ROUND_FLOOR
        d = +decimal.Decimal(x)
    f = float(d)
    if up and decimal.Decimal(f) < d:
        f = math.nextafter(f, math.inf)
    if not up and decimal.Decimal(f) > d:
        f = math.nextafter(f, -math.inf)
    return f


def _response(g: PeakGain, inputs: list[int]) -> EncoderResponse:
    link = [k for k, j in enumerate(inputs) if j % 2 == 0]
    motor = [k for k, j in enumerate(inputs) if j % 2 == 1]

    def s(v: list[float], ks: list[int], up: bool) -> float:
        if not ks:
            return 0.0
        total = math.fsum(v[k] for k in ks)  # correctly rounded: within half an ulp, inside the outward rounding
        return outward(total * (1 + 2e-16) if up else total * (1 - 2e-16), up)

    return EncoderResponse((s(g.positive, link, True), s(g.negative, link, True)),
                           (s(g.positive, motor, True), s(g.negative, motor, True)),
                           (s(g.positive_lower, link, False), s(g.negative_lower, link, False)),
                           (s(g.positive_lower, motor, False), s(g.negative_lower, motor, False)), g.steps)


def encoder_responses(loop: LoopModel) -> list[tuple[EncoderResponse, EncoderResponse] | None]:
    """Per joint: the certified responses of u_i and of q̇_i (= ė_i at rest) to every encoder error; the
    joints' blocks separately when A and B are block diagonal (checked exactly), else the whole loop."""
    A, B = loop.jacobian_ball(), loop.measurement_jacobian_ball()
    n = len(joint_blocks(loop))
    blocks = joint_blocks(loop)
    decoupled = all(A[r][c].is_zero() for bi, b in enumerate(blocks) for r in b for bj, b2 in enumerate(blocks)
                    if bi != bj for c in b2) and all(
        B[r][c].is_zero() for bi, b in enumerate(blocks) for r in b for c in range(2 * n) if c // 2 != bi)
    groups = [(b, [2 * i, 2 * i + 1], [i]) for i, b in enumerate(blocks)] if decoupled else \
        [(list(range(len(A))), list(range(2 * n)), list(range(n)))]
    out: list[tuple[EncoderResponse, EncoderResponse] | None] = [None] * n
    for rows_, cols, joints in groups:
        Ab = [[A[r][c] for c in rows_] for r in rows_]
        Bb = [[B[r][c] for c in cols] for r in rows_]
        outputs = [rows_.index(loop.names.index(f"j{i + 1}_{f}")) for i in joints for f in ("u_held", "plant_qd")]
        g = peak_gains(Ab, Bb, outputs)
        if g is None:
            continue
        for k, i in enumerate(joints):
            out[i] = (_response(g[2 * k], cols), _response(g[2 * k + 1], cols))
    return out


def _bits_needed(resp: EncoderResponse, lm: float, quadrature: int, margin: float) -> str:
    """The remedy: the link encoder resolution that brings the bound below the margin at this motor encoder, or
    the motor encoder lines when the motor encoder alone exceeds it, or that no realisable encoder does (beyond
    the spec validation's range: :data:`MAX_LINK_BITS`, :data:`MAX_MOTOR_LINES`)."""
    (Pq, Nq), (Pm, Nm) = resp.link, resp.motor
    gains = "lower RISE gains (alpha_iv, beta_iv) or velocity-filter cutoff, as far as rho allows (I3)"
    if margin <= 0:
        return ("no encoder helps: the reference and gravity alone need more than u_max; raise u_max or slow the "
                "reference")
    if max(lm * Pm, lm * Nm) >= margin:
        lm_max = margin / max(Pm, Nm)
        lines = math.ceil(2.0 * math.pi / (lm_max * quadrature))
        if lines > MAX_MOTOR_LINES:
            return (f"no realisable motor encoder: the motor encoder alone exceeds the margin and would need "
                    f"{lines} lines (LSB < {lm_max:.3g} rad; the spec allows at most {MAX_MOTOR_LINES}); {gains}")
        return (f"the motor encoder alone exceeds the margin: motor_lines > {lines} (LSB < {lm_max:.3g} rad), "
                f"then a finer link encoder; or {gains}")
    lq_max = min((margin - lm * Pm) / Pq if Pq > 0 else math.inf, (margin - lm * Nm) / Nq if Nq > 0 else math.inf)
    bits = math.ceil(math.log2(2.0 * math.pi / lq_max))
    if bits > MAX_LINK_BITS:
        return (f"no realisable link encoder: it would need {bits} bits (LSB < {lq_max:.3g} rad; the spec allows at "
                f"most {MAX_LINK_BITS}); {gains}")
    return f"link_bits >= {bits} (LSB < {lq_max:.3g} rad at this motor encoder), or {gains}"


def quantisation_conditions(spec: Spec, loop: LoopModel | None) -> list[Condition]:
    """Q[j]: the quantisation-driven |u_i| bound < u_max,i − u_need,i (required), with the steady |ė| floor it
    implies (a prediction, in the details)."""
    if loop is None:
        return [_unknown(spec, i, "the linearised loop could not be built (see rho)") for i in range(spec.n)]
    try:
        responses = encoder_responses(loop)
    except (Undecided, RuntimeError, ValueError, ZeroDivisionError) as exc:
        return [_unknown(spec, i, f"gains not certified: {exc}") for i in range(spec.n)]
    lq, lm = encoder_lsbs(spec)
    need = needed_torque(spec)
    edot_bound = PAPER_STEADY["proposed"][1]
    out = []
    for i in range(spec.n):
        r = responses[i]
        if r is None:
            out.append(_unknown(spec, i, "the l1 gain is not certified: I - |V^-1 A V| is not certified a "
                                         "nonsingular M-matrix (the loop is not certified stable, see rho, or is "
                                         "too close to an eigenvalue of modulus 1 for the float eigenvector basis)"))
            continue
        ru, re = r
        margin = spec.model.u_max[i] - need[i]
        qu, qu_lo = ru.bound(lq, lm), ru.bound(lq, lm, lower=True)
        qe = re.bound(lq, lm)
        if qu < margin:
            verdict, remedy = Verdict.PROVED, None
        elif qu_lo > margin:
            verdict, remedy = Verdict.DISPROVED, _bits_needed(ru, lm, spec.plant.sensors.quadrature, margin)
        else:
            verdict, remedy = Verdict.UNKNOWN, ("the certified bound straddles the margin: "
                                              + _bits_needed(ru, lm, spec.plant.sensors.quadrature, margin))
        out.append(Condition(
            id=f"Q[j{i + 1}]", equations=EQUATIONS,
            statement=(f"encoder quantisation (link {spec.plant.sensors.link_bits} bits, LSB {lq:.3g} rad; motor "
                       f"{spec.plant.sensors.motor_lines} lines x{spec.plant.sensors.quadrature}, LSB {lm:.3g} rad; "
                       "floor: error in (-LSB, 0]) through the linearised sampled-data loop drives |u| by at most "
                       f"{qu:.4g} Nm (certified peak-to-peak gain), < u_max - u_need = {spec.model.u_max[i]:g} - "
                       f"{need[i]:.4g} Nm; else some admissible encoder-error sequence chatters u at the limits. "
                       f"Steady |edot| floor it implies: <= {qe:.3g} rad/s (a prediction, not a verdict; the "
                       f"paper's steady bound {edot_bound:g} rad/s)"),
            verdict=verdict,
            method=("CasADi AD Jacobians A = dz+/dz and B = dz+/dw (w: the errors added to the link and motor encoder "
                    "readings) of the rho condition's loop, run in ball arithmetic; peak-to-peak gain sum_k |c A^k B| "
                    f"in ball arithmetic in a near-diagonal float basis taken exactly ({ru.steps} terms, iterated as "
                    "points with their rounding bounded) plus a certified tail |c~| (I - M)^-1 |T^K b~|, M >= |T| "
                    "(M-matrix by semipositivity); u_need sampled"),
            margin=(margin - qu) / spec.model.u_max[i],
            assumptions=[
                "linearisation at rest at q_d(0) with constant reference, no gravity in the loop (gravity and the "
                "reference enter only through u_need); the nonsmooth terms (Coulomb/Stribeck sgn in (32), the relay "
                "eta sgn(e_iv), the wave generator at exactly 0 torque) have derivative 0 there: the relay's own "
                "switching on the quantised errors is not in the bound",
                FROZEN_NOTE + " (neutral modes of the full Jacobian); their drift under quantisation noise is not "
                "in it",
                "rigid joint, tau_J one sample late, motor torque measured = held command (as rho)",
                "the bound holds for every encoder-error sequence in (-LSB, 0] (not only the one the quantiser "
                "produces): DISPROVED means a worst-case admissible sequence reaches the margin",
                f"u_need = max over {NEED_PHASES} reference phases of |M q_dd_d + G|/gear + I_m gear |q_dd_d| plus the "
                "true friction bound f_b|q_d_dot| + max(f_c, f_s) + a_p: sampled, Coriolis/centrifugal terms left "
                "out (proportional to q_d_dot^2)",
                "edot = qd of the plant at the samples (the reference velocity is 0 at the linearisation point)",
            ],
            required=True, joint=i + 1,
            details={
                "link_lsb_rad": lq, "motor_lsb_rad": lm, "quantiser": "floor",
                "u_link_gain_pos_neg": list(ru.link), "u_motor_gain_pos_neg": list(ru.motor),
                "edot_link_gain_pos_neg": list(re.link), "edot_motor_gain_pos_neg": list(re.motor),
                "u_quantisation_bound_Nm": qu, "u_quantisation_lower_Nm": qu_lo, "u_need_Nm": need[i],
                "u_max_Nm": spec.model.u_max[i], "u_margin_Nm": margin,
                "edot_floor_bound_rad_s": qe, "paper_steady_edot_rad_s": edot_bound,
                "terms_summed": ru.steps,
            },
            remedy=remedy,
        ))
    return out


def _unknown(spec: Spec, i: int, why: str) -> Condition:
    return Condition(id=f"Q[j{i + 1}]", equations=EQUATIONS, statement="encoder quantisation through the linearised "
                     "loop keeps |u| inside u_max - u_need", verdict=Verdict.UNKNOWN, method="peak-to-peak gain",
                     margin=None, assumptions=[why], required=True, joint=i + 1)


def compare_with_run(conditions: list[Condition], log: SimulationLog) -> None:
    """Adds the simulated run's steady |ė| (plant truth: max and 99th percentile, t ≥ 5 s outside the collision
    windows, simulate/metrics.py) and the share of its samples with |u| at u_max beside each Q[j]'s prediction."""
    steady = steady_mask(log)
    for c in conditions:
        j = (c.joint or 0) - 1
        if j < 0 or not steady.any():
            continue
        aed = np.abs(log.edot[steady, j])
        at_limit = float(np.mean(np.abs(log.u[:, j]) >= c.details.get("u_max_Nm", math.inf) * (1 - 1e-12)))
        c.details["simulated_steady_max_abs_edot_rad_s"] = float(aed.max())
        c.details["simulated_steady_p99_abs_edot_rad_s"] = float(np.percentile(aed, 99))
        c.details["simulated_share_of_samples_at_u_max"] = at_limit
