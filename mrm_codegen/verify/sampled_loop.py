"""The condition that decides stability of the discrete controller (I3, docs/conditions.md §6): the spectral
radius of the linearised sampled-data loop at the spec's sampling period T is below 1, per joint.

The loop and its Jacobian: :mod:`.linearisation`; the certificates of ρ < 1 or ρ > 1: :mod:`.spectral`. This
module states the condition, decides the verdict and gives the remedy (T*, the structural unit eigenvalue).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mrm_codegen.spec.schema import Spec
from mrm_codegen.verify.ball import Undecided
from mrm_codegen.verify.linearisation import (
    LoopModel,
    build_loop,
    independent_linear_loop,
    joint_blocks,
    largest_stable_period,
    near_unit,
)
from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.spectral import RadiusEnclosure, enclose_radius, simulate_decay_rate, upper_double
from mrm_codegen.verify.verdict import Condition, Verdict

ENCLOSURE_METHOD = ("eigenvalues enclosed in ball arithmetic (the exact zero pattern's diagonal blocks, balanced by "
                    "powers of 2, python-flint acb_mat.eig); rho and the margin 1 - rho from the enclosures")
STEIN_METHOD = ("Stein certificates P > 0, P - A'PA > 0 (or the inertia form) checked by Cholesky in ball arithmetic "
                "(the eigenvalues could not be isolated)")
#: the shortest sampling period a remedy may propose [s]: a joint controller sampled faster than 1 MHz needs
#: encoders, current loops and a bus no joint module has (the spec's 4 kHz is typical, 40 kHz fast)
MIN_REALISABLE_T = 1e-6
FROZEN_NOTE = "NN weights w_iv, w_c, w_a, w_p and the sgn integral Xi_sgn held frozen at the operating point"


@dataclass
class LoopAnalysis:
    loop: LoopModel
    A: np.ndarray
    eigenvalues: np.ndarray
    per_joint: list[RadiusEnclosure]
    blocks: list[list[int]]
    decoupled: bool
    T_star: float | None = None
    T_star_note: str = ""
    simulated_rate: list[float] = field(default_factory=list)
    sweep: list[tuple[float, float]] = field(default_factory=list)
    error: str | None = None


#: the tunable parameters the condition here reads (mrm_codegen/verify/dependence.py): the linearised loop of
#: (24) (α_e), (36)-(38) (α_iv, β_iv, γ_iv) and u3's slope in l at rest through the initial critic weights w_c0 of
#: the A13 "game" fit (Q, R, γ_ip). Not η_iv1 (the sgn term is not smooth, so not in it), P_v, α_c, α_a, α_p (the
#: weights are frozen, FROZEN_NOTE) nor W̄ (the projection (42) is inactive at rest).
READS: dict[str, frozenset[str]] = {
    "rho": frozenset({"alpha_e", "alpha_iv", "beta_iv", "gamma_iv", "gamma_p", "Q", "R"}),
}


def loop_conditions(model: ControllerModel) -> tuple[list[Condition], LoopAnalysis | None]:
    """ρ(A) < 1 per joint at the spec's T (required), with T*, the spectrum and the simulation check."""
    spec = model.spec
    try:
        loop = build_loop(model)
        A_ball = loop.jacobian_ball()
    except (Undecided, TypeError, RuntimeError, ValueError) as exc:
        return [_loop_unknown(spec, i, f"linearisation failed: {exc}") for i in range(spec.n)], None
    A = np.array([[float(v.mid()) for v in row] for row in A_ball])
    blocks = joint_blocks(loop)
    coupled = any(not A_ball[r][c].is_zero() for bi, b in enumerate(blocks) for r in b
                  for bj, b2 in enumerate(blocks) if bi != bj for c in b2)
    if coupled:  # certify the whole loop once; per-joint rows report the shared enclosure
        encl = [enclose_radius(A_ball)] * len(blocks)
    else:
        encl = [enclose_radius([[A_ball[r][c] for c in b] for r in b]) for b in blocks]
    nyq = 0.5 / max(spec.controller.velocity_filter_hz, spec.controller.ldot_filter_hz)
    spectrum = np.array([z for e in (encl[:1] if coupled else encl) for z in e.mid_eigenvalues()], dtype=complex)
    analysis = LoopAnalysis(loop, A, spectrum, encl, blocks, not coupled)
    try:
        analysis.simulated_rate = simulate_decay_rate(independent_linear_loop(model, loop), blocks)
    except (np.linalg.LinAlgError, ValueError) as exc:
        analysis.error = f"independent simulation failed: {exc}"
    Ts = np.geomspace(loop.T / 8, min(8 * loop.T, nyq * (1 - 1e-9)), 33)
    analysis.sweep = [(float(T), max(loop.radius(float(T), j) for j in range(len(blocks)))) for T in Ts]
    out = []
    for i, (b, e) in enumerate(zip(blocks, encl, strict=True)):
        ev = e.mid_eigenvalues()
        structural = any(near_unit(z) for z in e.eigenvalues) or (
            e.upper is not None and e.lower is not None and e.lower < 1.0 < e.upper and e.upper - e.lower < 1e-9)
        T_star, how = largest_stable_period(loop, i, nyq, skip_unit=structural)
        if e.below_one:
            verdict = Verdict.PROVED
        elif e.above_one:
            verdict = Verdict.DISPROVED
        else:
            verdict = Verdict.UNKNOWN
        # the slowest mode is the filtered-error pole 1 - alpha_e T of (24), which sets the margin; report
        # the largest other modulus too, the one the RISE / tau_F / filter interaction of I3 moves
        slow = 1.0 - spec.gains.alpha_e[i] * loop.T
        others = [abs(v) for v in ev if abs(v - slow) > 10 * spec.gains.alpha_e[i] * loop.T]
        fast = max(others) if others else float("nan")
        if verdict is Verdict.PROVED:
            remedy = None
        elif structural:
            remedy = ("an eigenvalue at 1 to rounding, which ball arithmetic cannot place on either side: the "
                      "I1 invariant l - e_iv - int B u3 = const is conserved when u3 has zero slope in l at "
                      "rest (zero critic weights, critic_init = 'zero'); a stabilising critic (critic_init = "
                      "'game') moves it inside the unit circle. "
                      + ((f"The other modes need T < {T_star:.4g} s." if T_star >= MIN_REALISABLE_T else
                          "The other modes: " + period_remedy(T_star, how)) if T_star else how))
        else:
            remedy = period_remedy(T_star, how)
        out.append(Condition(
            id=f"rho[j{i + 1}]", equations=["I3", "(24)", "(13)", "(32)", "(36)-(38)", "(50)", "(64)", "(71)"],
            statement=f"spectral radius of the linearised sampled-data loop at T = {loop.T:g} s is < 1 (the "
                      f"margin is the (24) pole 1 - alpha_e T = {slow:.6g}; largest other mode |lambda| = "
                      f"{fast:.4g}); a smooth linearisation at rest: the Coulomb/Stribeck relay of (32) and the "
                      "true Stribeck slope are not in it (docs/simulation.md: limit cycle at 200 Hz filters)",
            verdict=verdict,
            method="CasADi AD Jacobian of the step IR composed with a rigid linear joint (ZOH), run in ball "
                   "arithmetic; " + (ENCLOSURE_METHOD if e.eigenvalues else STEIN_METHOD),
            margin=1.0 - e.upper if e.upper is not None else None,
            assumptions=[
                "linearisation at rest at q_d(0) with constant reference, no gravity; nonsmooth terms "
                "(Coulomb/Stribeck sgn in (32), the relay eta sgn(e_iv), the wave generator at exactly 0 "
                "torque) have derivative 0 there", FROZEN_NOTE + " (neutral modes of the full Jacobian)",
                f"rigid joint: link inertia M_ii = {loop.inertias[i]:.6g} kg m^2 at q_d(0) (docs/plant.md §2), motor "
                "inertia reflected, true viscous friction; tau_J = M_ii qdd at the end of the last interval "
                "(one-sample-delayed tau_F feedback), motor torque measured = held command",
                "ideal encoders (no quantisation), plant's true compliance (4), (8), (11)",
                "spec floats and CasADi's float constants taken exactly",
                "decoupled joints: the linearised loop is block diagonal (checked exactly)" if not coupled else
                "joints coupled: the whole loop certified once",
            ],
            required=True, joint=i + 1,
            details={
                "T_s": loop.T, "rho_numeric": e.numeric, "largest_other_mode_modulus": fast,
                "rho_certified_lower": e.lower, "rho_certified_upper": e.upper,
                "eigenvalues": [[v.real, v.imag] for v in ev],
                "eigenvalue_radius_max": max((upper_double(z.rad()) for z in e.eigenvalues), default=None),
                "states": [loop.names[k] for k in b], "link_inertia": loop.inertias[i],
                "equilibrium_residual": loop.equilibrium_residual,
                "largest_stable_T_s": T_star, "largest_stable_T_note": how,
                "simulated_decay_rate": analysis.simulated_rate[i] if analysis.simulated_rate else None,
                "structural_unit_eigenvalue": structural,
            },
            remedy=remedy,
        ))
    return out, analysis


def period_remedy(T_star: float | None, how: str) -> str:
    """The remedy from the largest stable period: T < T* when T* is realisable (>= :data:`MIN_REALISABLE_T`), else
    that no sampling period is, and the gains must change."""
    if T_star is None:
        return how + "; or a higher velocity-filter cutoff / lower RISE gains (I3)"
    if T_star < MIN_REALISABLE_T:
        return (f"no realisable sampling period: rho < 1 would need T < {T_star:.4g} s, below "
                f"{MIN_REALISABLE_T:g} s ({how}); change the gains instead: lower RISE gains (alpha_iv, beta_iv) or "
                "a higher velocity-filter cutoff (I3)")
    return f"T < {T_star:.4g} s ({how}); or a higher velocity-filter cutoff / lower RISE gains (I3)"


def _loop_unknown(spec: Spec, i: int, why: str) -> Condition:
    return Condition(id=f"rho[j{i + 1}]", equations=["I3"], statement="spectral radius of the linearised "
                     "sampled-data loop < 1", verdict=Verdict.UNKNOWN, method="linearisation", margin=None,
                     assumptions=[why], required=True, joint=i + 1)
