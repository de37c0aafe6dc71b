"""Trajectory-dependent conditions, evaluated on a simulated run (``mrm_codegen.simulate``).

Verdicts here are at most ``SAMPLED``: a bound that holds at N samples of a named trajectory is evidence,
not proof. A sample that violates a condition is a genuine counterexample (``DISPROVED``), with the time.

* (48) corrected (docs/conditions.md §2): η_iv1 > sup|Ṅ| + sup|N̈|/β_iv with N = ν_i + p_i − ŵ_ivᵀσ_iv and
  ν_i + p_i = q̈ − φ_i − B_i u_i (A1). Divided differences of the samples are *lower* bounds of the sups
  (mean-value theorem), so a violation at the samples is a violation of the condition.
* (B4), (B5) as printed, pointwise (docs/conditions.md §3, n nᵀ read as ‖n‖², E22):
  z_ia < 4R²l̇²/(B²m²), z_ip < 4γ²l̇²/m², m = ψᵀψ + 1, ψ = ∇σ_c(l) l̇. Both bounds vanish where l̇ = 0.
* the persistence-of-excitation level of the critic regressor (the meaningful replacement):
  β_PE = min_t λ_min((1/T_w)∫_{t−T_w}^t n nᵀ), n = ψ/m.
* the sampled parts of Properties 2 and 3: |U_iz| ≤ ρ_iU, |V_iz| ≤ ρ_iV, |τ_J − τ̂_F| ≤ ρ_die (E11).

Every number here is computed with the same bits on every machine (docs/reproducibility.md): the controller's
expressions are evaluated with the exp kernel's NumPy twin (:mod:`mrm_codegen.backends.numpy_exp`, not ``np.exp``,
which NumPy dispatches by CPU), sums are elementwise reductions in a fixed order (no BLAS), and the Gram matrices'
eigenvalues come from the Jacobi method of :mod:`mrm_codegen.backends.jacobi` (not LAPACK).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from mrm_codegen.backends import numpy_exp
from mrm_codegen.backends.jacobi import symmetric_eigenvalues
from mrm_codegen.simulate.learning import PE_STRIDE, PE_WINDOW, critic_regressor, resolution, window_grams
from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.verdict import Condition, Verdict

#: the PE window T_w and its stride, the critic regressor and its Gram matrices are simulate/learning.py's
#: definitions (the figure and table2.md of ``simulate`` state the same numbers)
SAMPLED_NOTE = "evidence at the samples of one simulated run, not a proof"


@dataclass
class TrajectoryData:
    """Series for the report's plots."""

    t: np.ndarray
    b4: list[np.ndarray] = field(default_factory=list)
    b5: list[np.ndarray] = field(default_factory=list)
    pe_t: np.ndarray | None = None
    pe_level: list[np.ndarray] = field(default_factory=list)
    N_dot: list[np.ndarray] = field(default_factory=list)


def run_description(log: Any) -> str:
    s = log.settings
    return (f"simulated run: method {s.get('method')}, {s.get('duration_s')} s, plant {s.get('plant_level')}, "
            f"collisions mode {s.get('collision_mode')} seed {s.get('seed')} ({s.get('n_collisions')} pulses), "
            f"controller '{s.get('controller_impl')}', T = {s.get('controller_period_s')} s, "
            f"{'quantised' if s.get('quantised_sensors') else 'ideal'} sensors, {len(log.t)} samples")


#: the functions an expression evaluated here may contain: exp by the kernel's twin, the others exact in IEEE
#: arithmetic (a new function must get a machine-independent evaluation before it is admitted)
_EXACT_FUNCTIONS = (sp.exp, sp.sign, sp.Abs, sp.Max, sp.Min, sp.Piecewise)


def _lambdify(model: ControllerModel, name: str, stop_names: list[str]):
    """An IR intermediate as a NumPy function of the stop intermediates (parameters substituted), machine-independent:
    exp is :func:`mrm_codegen.backends.numpy_exp.exp`; powers must be integer or 1/2 (exact)."""
    stops = [model.intermediate(s) for s in stop_names]
    e = model.inline(model.intermediate(name), frozenset(stops)).xreplace(model.param_substitution())
    for sub in sp.preorder_traversal(e):
        if isinstance(sub, sp.Function) and not isinstance(sub, _EXACT_FUNCTIONS):
            raise NotImplementedError(f"{name}: {sub.func} has no machine-independent NumPy evaluation here")
        if sub.is_Pow and not (sub.exp.is_Integer or sub.exp == sp.Rational(1, 2)):
            raise NotImplementedError(f"{name}: the power {sub} has no machine-independent NumPy evaluation here")
    return sp.lambdify(stops, e, [{"exp": numpy_exp.exp}, "numpy"])


def _nn_output(model: ControllerModel, log: Any, i: int) -> np.ndarray:
    """ŵ_ivᵀσ_iv at each sample: ν̂ − δ_iv with δ_iv = α_iv e_iv + Ξ_lin + Ξ_sgn (37), (39)."""
    alpha = model.param(i, "alpha_iv")
    return (log.diag_of("nu_hat", i) - alpha * log.diag_of("e_iv", i) - log.state_of("xi_lin", i)
            - log.state_of("xi_sgn", i))


def _phi(model: ControllerModel, log: Any, i: int) -> np.ndarray:
    """φ_i = −B_i(F̂_i(x_i2) + τ̂_iF/γ_i) (22) from the logged x_i2 and τ̂_F (the controller's own φ)."""
    F_hat = _lambdify(model, f"j{i + 1}_F_hat", [f"j{i + 1}_x2"])
    x2 = log.diag_of("x2", i)
    B = model.input_gain(i)
    return -B * (np.broadcast_to(F_hat(x2), x2.shape) + log.diag_of("tau_F_hat", i) / model.param(i, "gear"))


def _divided_difference_bound(N: np.ndarray, h: float, beta: float) -> dict[str, float]:
    d1 = np.diff(N) / h
    d2 = np.diff(N, 2) / h**2
    k1, k2 = int(np.argmax(np.abs(d1))), int(np.argmax(np.abs(d2)))
    return {"sup_N_dot_lower": float(abs(d1[k1])), "sup_N_ddot_lower": float(abs(d2[k2])),
            "bound_lower": float(abs(d1[k1]) + abs(d2[k2]) / beta), "k_dot": k1, "k_ddot": k2 + 1}


def condition_48(model: ControllerModel, log: Any, data: TrajectoryData) -> list[Condition]:
    out = []
    h = float(log.t[1] - log.t[0])
    run = run_description(log)
    for i in range(model.spec.n):
        B = model.input_gain(i)
        u_prev = log.u[:-1, i]
        nu_p = log.qdd[1:, i] - _phi(model, log, i)[1:] - B * u_prev
        N = nu_p - _nn_output(model, log, i)[1:]
        beta, eta = model.param(i, "beta_iv"), model.param(i, "eta_iv1")
        est = _divided_difference_bound(N, h, beta)
        # the same with the plant's true joint torque and velocity instead of the controller's estimates
        gear = model.param(i, "gear")
        F_true = _lambdify(model, f"j{i + 1}_F_hat", [f"j{i + 1}_x2"])
        qd = log.qd[1:, i]
        phi_true = -B * (np.broadcast_to(F_true(qd), qd.shape) + log.tau_J[1:, i] / gear)
        N_true = log.qdd[1:, i] - phi_true - B * u_prev - _nn_output(model, log, i)[1:]
        est_true = _divided_difference_bound(N_true, h, beta)
        collision = _divided_difference_bound(-B * log.d_c[1:, i], h, beta)
        data.N_dot.append(np.abs(np.diff(N)) / h)
        violated = eta <= est["bound_lower"]
        t_at = float(log.t[1 + est["k_dot"]])
        out.append(Condition(
            id=f"48-eta1[j{i + 1}]", equations=["(48)", "E18", "E16", "(43)"],
            statement="eta_iv1 > sup|N'| + sup|N''|/beta_iv, N = nu_i + p_i - w_iv' sigma_iv (docs/conditions.md §2, "
                      "practical form of (48a) corrected)",
            verdict=Verdict.DISPROVED if violated else Verdict.SAMPLED,
            method="sampled from simulation ground truth: nu_i + p_i = qdd - phi_i - B_i u_i (A1); first and "
                   "second divided differences at the controller rate are lower bounds of the sups (mean-value "
                   "theorem)",
            margin=(eta - est["bound_lower"]) / est["bound_lower"] if est["bound_lower"] > 0 else math.inf,
            assumptions=[run, SAMPLED_NOTE, "u over the interval before the sample pairs with qdd at the sample "
                         "(zero-order hold)", "(48b) eta_iv2 > m_iv4 is not checked: eta_iv2 is a free analysis "
                         "constant (docs/conditions.md §2)", "N treated as C^2 between samples (else the sups are "
                         "infinite and the condition fails anyway)"],
            required=False, joint=i + 1,
            details={"eta_iv1": eta, **est, "t_of_max_N_dot_s": t_at,
                     "in_collision": _in_collision(log, t_at, i),
                     "with_true_tau_J_and_qd": est_true,
                     "collision_term_alone": {"bound": collision["bound_lower"],
                                              "sup_p_dot": collision["sup_N_dot_lower"],
                                              "sup_p_ddot": collision["sup_N_ddot_lower"]},
                     "samples": int(N.size)},
            remedy=(f"eta_iv1 > {est['bound_lower']:.4g} rad/s^3 at least (this run's lower bound, dominated by "
                    "the sample-to-sample jumps of the sampled-data signals); the collision term p = -B d_c "
                    f"alone has sup|p'| + sup|p''|/beta_iv >= {collision['bound_lower']:.4g} "
                    "(docs/conditions.md §2, E21)")
            if violated else None,
        ))
    return out


def _in_collision(log: Any, t: float, joint: int) -> bool:
    return any(t0 <= t <= t0 + d for t0, d, j, _ in log.collisions if j == joint)


def _critic_signals(model: ControllerModel, log: Any, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(l̇, ψ [samples × N_c], m = ψᵀψ + 1) of the critic regressor (57) from the logged l and l̇."""
    l, ldot = log.diag_of("l", i), log.diag_of("ldot", i)
    grads = []
    for k in range(model.structure.n_hidden_c):
        g = _lambdify(model, f"j{i + 1}_grad_sigma_c_{k}", [f"j{i + 1}_l"])
        grads.append(np.broadcast_to(g(l), l.shape))
    psi, m = critic_regressor(np.stack(grads, axis=1), ldot)
    return ldot, psi, m


def conditions_b4_b5(model: ControllerModel, log: Any, data: TrajectoryData) -> list[Condition]:
    out = []
    run = run_description(log)
    for i in range(model.spec.n):
        ldot, psi, m = _critic_signals(model, log, i)
        R, B, g = model.param(i, "R"), model.input_gain(i), model.param(i, "gamma_p")
        b4 = 4 * R**2 * ldot**2 / (B**2 * m**2)
        b5 = 4 * g**2 * ldot**2 / m**2
        data.b4.append(b4)
        data.b5.append(b5)
        s = np.sign(ldot)
        zero = np.flatnonzero(s == 0)
        cross = np.flatnonzero(s[:-1] * s[1:] < 0)
        t_zero = float(log.t[zero[0]]) if zero.size else None
        t_cross = float(log.t[cross[0] + 1]) if cross.size else None
        fails = bool(zero.size or cross.size)
        where = "; ".join(x for x in (f"ldot = 0 exactly at t = {t_zero:.4g} s" if t_zero is not None else "",
                                      f"first sign change of ldot at t = {t_cross:.4g} s" if t_cross is not None
                                      else "") if x)
        for cid, eq, bound, rhs in (("B4", "(B4)", b4, "4 R_i^2 ldot^2/(B_i^2 m^2)"),
                                    ("B5", "(B5)", b5, "4 gamma_ip^2 ldot^2/m^2")):
            out.append(Condition(
                id=f"{cid}-printed[j{i + 1}]", equations=[eq, "(B3)", "(57)", "E22", "Theorem 2"],
                statement=f"there is a constant z > 0 below {eq} at every t: z < {rhs} "
                          "(n n' read as ||n||^2, docs/conditions.md §3)",
                verdict=Verdict.DISPROVED if fails else Verdict.SAMPLED,
                method="pointwise along the simulated trajectory with the critic regressor's ldot (A9); a sign "
                       "change of ldot between samples means ldot = 0 at some instant (ldot continuous in the "
                       "continuous-time setting of Theorem 2), where the bound is 0",
                margin=float(np.min(bound)),
                assumptions=[run, "the bound is the printed one with ||grad sigma_c|| cancelled "
                             "(docs/conditions.md §3)"],
                required=False, joint=i + 1,
                details={"min_bound_at_samples": float(np.min(bound)), "median_bound": float(np.median(bound)),
                         "ldot_exact_zeros": int(zero.size), "ldot_sign_changes": int(cross.size),
                         "first_exact_zero_s": t_zero, "first_sign_change_s": t_cross},
                remedy=(f"unsatisfiable as printed: the bound is 0 wherever ldot = 0 ({where}); use the PE "
                        "condition instead (docs/conditions.md §3)") if fails else None,
            ))
    return out


def condition_pe(model: ControllerModel, log: Any, data: TrajectoryData,
                 window: float = PE_WINDOW, stride: float = PE_STRIDE) -> list[Condition]:
    out = []
    h = float(log.t[1] - log.t[0])
    w = max(1, int(round(window / h)))
    step = max(1, int(round(stride / h)))
    run = run_description(log)
    for i in range(model.spec.n):
        _, psi, m = _critic_signals(model, log, i)
        n = psi / m[:, None]
        # (1/T_w)∫ n nᵀ dt with the rectangle rule, each window summed on its own (no cancellation of running sums)
        ends, G = window_grams(n, w, step)
        if ends.size == 0:
            out.append(_unknown_pe(model, i, "run shorter than one PE window"))
            continue
        lam = symmetric_eigenvalues(G)
        lam_min, lam_max = lam[:, 0], lam[:, -1]
        data.pe_t = log.t[ends - 1]
        data.pe_level.append(lam_min)
        k = int(np.argmin(lam_min))
        beta_pe = float(lam_min[k])
        res = resolution(float(np.max(lam_max)), n.shape[1])
        excited = beta_pe > res
        out.append(Condition(
            id=f"PE[j{i + 1}]", equations=["(57)", "(58)", "(B3)", "E22", "Theorem 2"],
            statement=f"persistence of excitation of the critic regressor: beta_PE = min_t lambda_min("
                      f"(1/T_w) int n n' dt) > 0, n = psi/(psi'psi + 1), T_w = {window:g} s (chosen by the tool)",
            verdict=Verdict.SAMPLED if excited else Verdict.UNKNOWN,
            method=f"sampled: {ends.size} windows every {stride:g} s along the run, eigenvalues of the windowed Gram "
                   "matrix by the Jacobi method",
            margin=beta_pe,
            assumptions=[run, SAMPLED_NOTE, f"lambda_min below {res:.3g} (64 eps N_c max lambda_max) is "
                         "not distinguishable from 0 in float64"],
            required=False, joint=i + 1,
            details={"beta_PE": beta_pe, "t_of_min_s": float(data.pe_t[k]), "window_s": window,
                     "max_lambda_max": float(np.max(lam_max)), "numerical_resolution": res,
                     "median_lambda_min": float(np.median(lam_min))},
            remedy=None if excited else "not persistently exciting at working precision (steady tracking: "
            "l and ldot ~ 0); the critic weights cannot converge to w_ic (docs/conditions.md §3)",
        ))
    return out


def _unknown_pe(model: ControllerModel, i: int, why: str) -> Condition:
    return Condition(id=f"PE[j{i + 1}]", equations=["(57)", "(B3)", "E22"], statement="persistence of excitation",
                     verdict=Verdict.UNKNOWN, method="sampled", margin=None, assumptions=[why], required=False,
                     joint=i + 1)


def property_sampled(model: ControllerModel, log: Any) -> list[Condition]:
    """|U_iz| ≤ ρ_iU, |V_iz| ≤ ρ_iV (20) and |τ_J − τ̂_F| ≤ ρ_die (Property 3, E11) at the samples."""
    from mrm_codegen.plant.parameters import true_axes

    spec = model.spec
    zl, zm = true_axes(spec)
    run = run_description(log)
    out = []
    for i in range(spec.n):
        Im = spec.model.motor_inertia[i]
        U = Im * sum((float(zm[i] @ zl[j]) * log.qdd[:, j] for j in range(i)), np.zeros(len(log.t)))
        V = Im * sum((float(zm[i] @ np.cross(zl[k], zl[j])) * log.qd[:, k] * log.qd[:, j]
                      for j in range(1, i) for k in range(j)), np.zeros(len(log.t)))
        rows = [("|U_iz| <= rho_iU", float(np.max(np.abs(U))), spec.bounds.rho_U[i]),
                ("|V_iz| <= rho_iV", float(np.max(np.abs(V))), spec.bounds.rho_V[i])]
        ok = all(v <= r for _, v, r in rows)
        out.append(Condition(
            id=f"P2-IDC[j{i + 1}]", equations=["Property 2", "(17)", "(18)", "(20)", "E14"],
            statement="|U_iz| <= rho_iU and |V_iz| <= rho_iV along the run (U, V from (17) with the plant's "
                      "true, misaligned axes)",
            verdict=Verdict.SAMPLED if ok else Verdict.DISPROVED, method="sampled from simulation ground truth",
            margin=min((r - v) / r if r > 0 else (0.0 if v == 0 else -math.inf) for _, v, r in rows),
            assumptions=[run, SAMPLED_NOTE, "rho_iU, rho_iV read as Nm (E10)"], required=False, joint=i + 1,
            details={"rows": [{"term": n, "max": v, "rho": r} for n, v, r in rows]},
            remedy=None if ok else "the IDC bound is exceeded on this run",
        ))
        err = np.abs(log.tau_J[:, i] - log.diag_of("tau_F_hat", i))
        k = int(np.argmax(err))
        rho = spec.bounds.rho_die[i]
        ok = float(err[k]) <= rho
        out.append(Condition(
            id=f"P3-die[j{i + 1}]", equations=["Property 3", "(13)", "(19)", "E11"],
            statement="|d_ie| <= rho_die with d_ie read as the joint-torque estimation error tau_J - tau^_F (E11)",
            verdict=Verdict.SAMPLED if ok else Verdict.DISPROVED,
            method="sampled from simulation ground truth (torque sensor vs the controller's (13))",
            margin=(rho - float(err[k])) / rho if rho > 0 else -math.inf,
            assumptions=[run, SAMPLED_NOTE], required=False, joint=i + 1,
            details={"max_abs_error_Nm": float(err[k]), "t_of_max_s": float(log.t[k]), "rho_die": rho,
                     "rms_error_Nm": float(np.sqrt(np.mean(err**2)))},
            remedy=None if ok else f"the estimate (13) errs by {err[k]:.3g} Nm > rho_die at t = {log.t[k]:.4g} s "
            "(E9: encoder resolution vs the compliance)",
        ))
    return out


def first_non_finite(log: Any) -> float | None:
    """Time of the first sample with a NaN/inf in any channel the conditions read (None: all finite)."""
    arrays = [log.u, log.diag, log.state, log.q, log.qd, log.qdd, log.tau_J, log.d_c]
    bad = np.zeros(len(log.t), dtype=bool)
    for a in arrays:
        a = np.asarray(a, dtype=float).reshape(len(log.t), -1)
        bad |= ~np.all(np.isfinite(a), axis=1)
    k = np.flatnonzero(bad)
    return float(log.t[k[0]]) if k.size else None


def trajectory_conditions(model: ControllerModel, log: Any) -> tuple[list[Condition], TrajectoryData]:
    """Every sampled condition on ``log``; a run with non-finite samples gives UNKNOWN throughout (a NaN
    comparison is False in both directions and must not turn into a verdict)."""
    data = TrajectoryData(t=np.asarray(log.t))
    t_bad = first_non_finite(log)
    if t_bad is not None or len(log.t) < 3:
        why = (f"the simulated run has non-finite values from t = {t_bad:.6g} s (diverged)" if t_bad is not None
               else "the simulated run has fewer than 3 samples")
        return unavailable(model, why), data
    conds = condition_48(model, log, data) + conditions_b4_b5(model, log, data) + condition_pe(model, log, data)
    conds += property_sampled(model, log)
    return conds, data


def unavailable(model: ControllerModel, why: str) -> list[Condition]:
    """Placeholders when no simulation could be run: every trajectory condition UNKNOWN."""
    out = []
    for i in range(model.spec.n):
        for cid, eqs in (("48-eta1", ["(48)", "E18"]), ("B4-printed", ["(B4)"]), ("B5-printed", ["(B5)"]),
                         ("PE", ["(57)", "(B3)"]), ("P2-IDC", ["Property 2", "(20)"]),
                         ("P3-die", ["Property 3", "E11"])):
            out.append(Condition(id=f"{cid}[j{i + 1}]", equations=eqs, statement="trajectory-dependent condition",
                                 verdict=Verdict.UNKNOWN, method="sampled (no simulation)", margin=None,
                                 assumptions=[why], required=False, joint=i + 1))
    return out
