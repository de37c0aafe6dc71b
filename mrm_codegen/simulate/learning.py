"""Critic learning made visible: how far the critic weights ŵ_ic move, where (inside or outside the collision
windows), and how excited their regressor is (docs/simulation.md, "Critic learning").

The regressor and its excitation are defined here once, and ``verify`` (docs/conditions.md §3) uses the same
definitions: ψ_ic = ∇σ_ic(l_i) l̇_i (57), m = ψᵀψ + 1, n = ψ/m (the normalisation of (57): ŵ̇_ic = −α_c ψ (ψᵀŵ +
U)/m² = −α_c n (ψᵀŵ + U)/m), and the windowed Gram matrix G(t) = (1/T_w)∫_{t−T_w}^t n nᵀ by the rectangle rule,
each window summed on its own (fixed order, no BLAS), its eigenvalues by the Jacobi method
(:mod:`mrm_codegen.backends.jacobi`), ∇σ_c by the exp kernel's NumPy twin: the numbers are the same on every
machine (docs/reproducibility.md).

From one run of the proposed method, per joint:

* ‖ŵ_c(0)‖, ‖ŵ_c(t_end)‖, the net drift ‖ŵ_c(t_end) − ŵ_c(0)‖ (relative to ‖ŵ_c(0)‖ when that is not 0) and the
  largest relative change along the run;
* the path Σ_k ‖ŵ_c(t_{k+1}) − ŵ_c(t_k)‖ over the logged samples and the share of it whose step starts outside
  the collision windows [t0, t0 + D + POST_S] (:func:`~mrm_codegen.simulate.metrics.collision_mask`), beside the
  share of the run's time outside them (equal shares: the collisions do not drive the learning);
* the smallest and largest eigenvalue of the run-averaged Gram matrix (1/K) Σ n nᵀ and the smallest of the
  windowed ones (β_PE of docs/conditions.md §3), each λ_min below the float64 resolution 64·eps·N_c·λ_max
  meaning "not persistently exciting at working precision", and the median ‖ψ‖ and m (the normalisation's
  factor 1/m² on every step).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from mrm_codegen.backends import numpy_exp
from mrm_codegen.backends.jacobi import symmetric_eigenvalues
from mrm_codegen.simulate.log import SimulationLog
from mrm_codegen.simulate.metrics import collision_mask, joint_metrics
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic import basis
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.parameters import joint_param_values

PE_WINDOW = 2.0      #: T_w [s] (1–5 s are reasonable, docs/conditions.md §3)
PE_STRIDE = 0.05     #: spacing of the evaluated windows [s]


# --------------------------------------------------------------------------------------------------
# the definitions (shared with verify/trajectory.py)


def critic_regressor(grad: np.ndarray, ldot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ψ [samples × N_c], m [samples]): ψ = ∇σ_c(l) l̇ (57) from the gradient at each sample, m = ψᵀψ + 1."""
    psi = grad * ldot[:, None]
    m = np.sum(psi * psi, axis=1) + 1.0
    return psi, m


def window_grams(n: np.ndarray, w: int, step: int) -> tuple[np.ndarray, np.ndarray]:
    """(ends, G): the Gram matrices (1/w) Σ n nᵀ of the windows of ``w`` samples ending (exclusive) at ``ends``,
    one every ``step`` samples, each summed on its own (no cancellation of running sums); none when the run is
    shorter than one window."""
    outer = n[:, :, None] * n[:, None, :]
    ends = np.arange(w, len(n) + 1, step)
    if ends.size == 0:
        return ends, np.zeros((0, n.shape[1], n.shape[1]))
    return ends, np.stack([outer[e - w:e].sum(axis=0) for e in ends]) / w


def resolution(lam_max: float, n_c: int) -> float:
    """λ_min below this (64·eps·N_c·λ_max) is not distinguishable from 0 in float64 (docs/conditions.md §3)."""
    return 64 * np.finfo(float).eps * lam_max * n_c


def critic_gradient(spec: Spec, joint: int) -> Callable[[np.ndarray], np.ndarray]:
    """∇σ_c(l) of joint ``joint`` (0-based) as a NumPy function [samples] → [samples × N_c]: the basis of
    :func:`~mrm_codegen.symbolic.basis.critic_basis` differentiated by SymPy (as the step's (52)), with the
    spec's spacing and width as exact rationals, exp by the kernel's NumPy twin."""
    st = Structure.from_spec(spec)
    jp = joint_param_values(spec, joint)
    ls = sp.Symbol("l", real=True)
    grads = basis.gradient(basis.critic_basis(ls, st.critic_basis, st.n_hidden_c, sp.Rational(jp["critic_scale"]),
                                              sp.Rational(jp["critic_width"])), ls)
    f = sp.lambdify(ls, grads, [{"exp": numpy_exp.exp}, "numpy"])

    def grad(l: np.ndarray) -> np.ndarray:
        return np.stack([np.broadcast_to(g, l.shape) for g in f(l)], axis=1)

    return grad


# --------------------------------------------------------------------------------------------------
# one run


@dataclass
class JointLearning:
    """The series the figure draws and the numbers ``table2.md`` and ``metrics.json`` state, for one joint."""

    weights: np.ndarray          #: ŵ_c at the logged samples [samples × N_c]
    pe_t: np.ndarray             #: end time of each PE window [s]
    pe_min: np.ndarray           #: λ_min of each windowed Gram matrix
    pe_max: np.ndarray           #: λ_max of each windowed Gram matrix
    summary: dict[str, Any] = field(default_factory=dict)


def _norm(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.sum(x * x, axis=-1))


def joint_learning(log: SimulationLog, joint: int, grad: Callable[[np.ndarray], np.ndarray],
                   window: float = PE_WINDOW, stride: float = PE_STRIDE) -> JointLearning:
    nc = sum(1 for s in log.state_names if s.startswith(f"j{joint + 1}_w_c_"))
    W = np.stack([log.state_of(f"w_c_{k}", joint) for k in range(nc)], axis=1)
    w0, wT = W[0], W[-1]
    n0 = float(_norm(w0))
    dist = _norm(W - w0)
    steps = _norm(np.diff(W, axis=0))
    inside = collision_mask(log)[:-1]
    path = float(steps.sum())
    psi, m = critic_regressor(grad(log.diag_of("l", joint)), log.diag_of("ldot", joint))
    n = psi / m[:, None]
    G_run = (n[:, :, None] * n[:, None, :]).sum(axis=0) / len(n)
    lam_run = symmetric_eigenvalues(G_run)
    h = float(log.t[1] - log.t[0])
    ends, G = window_grams(n, max(1, int(round(window / h))), max(1, int(round(stride / h))))
    lam = symmetric_eigenvalues(G) if len(ends) else np.zeros((0, nc))
    res_run = resolution(float(lam_run[-1]), nc)
    beta_pe = float(lam[:, 0].min()) if len(ends) else None
    res_win = resolution(float(lam[:, -1].max()), nc) if len(ends) else None
    s = {
        "norm_w_c_start": n0, "norm_w_c_end": float(_norm(wT)),
        "drift": float(dist[-1]), "relative_drift": float(dist[-1] / n0) if n0 > 0 else None,
        "max_relative_change": float(dist.max() / n0) if n0 > 0 else None, "max_drift": float(dist.max()),
        "path": path,
        "path_share_outside_collisions": float(steps[~inside].sum() / path) if path > 0 else None,
        "time_share_outside_collisions": float(np.mean(~inside)) if inside.size else None,
        "gram_run_lambda_min": float(lam_run[0]), "gram_run_lambda_max": float(lam_run[-1]),
        "gram_run_resolution": res_run, "gram_run_full_rank": bool(lam_run[0] > res_run),
        "beta_pe_windowed": beta_pe, "windowed_resolution": res_win,
        "pe_windowed": None if beta_pe is None else bool(beta_pe > res_win),
        "median_norm_psi": float(np.median(_norm(psi))), "median_m": float(np.median(m)),
        "mean_abs_e": float(np.mean(np.abs(log.e[:, joint]))), "max_abs_e": float(np.max(np.abs(log.e[:, joint]))),
    }
    return JointLearning(W, log.t[ends - 1] if len(ends) else ends.astype(float), lam[:, 0], lam[:, -1], s)


@dataclass
class Learning:
    """Critic learning of the proposed run and of its zero-initialised twin (None when not run)."""

    log: SimulationLog
    joints: list[JointLearning]
    zero_log: SimulationLog | None = None
    zero_joints: list[JointLearning] | None = None
    settings: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The ``learning`` entry of metrics.json."""
        out: dict[str, Any] = {**self.settings, "proposed": {f"joint{j + 1}": jl.summary
                                                             for j, jl in enumerate(self.joints)}}
        if self.zero_joints is not None:
            out["proposed_zero_init"] = {f"joint{j + 1}": jl.summary for j, jl in enumerate(self.zero_joints)}
        return out

    def draw(self, path) -> None:
        from mrm_codegen.simulate.learning_figure import learning_figure

        learning_figure(path, self.log, self.joints, self.zero_log, self.zero_joints, self.settings["pe_window_s"])


def analyse(spec: Spec, log: SimulationLog, zero_log: SimulationLog | None = None,
            window: float = PE_WINDOW, stride: float = PE_STRIDE) -> Learning:
    """The learning of the proposed run ``log`` (and of ``zero_log``, the same run with ŵ_c(0) = 0)."""
    grads = [critic_gradient(spec, j) for j in range(spec.n)]
    joints = [joint_learning(log, j, grads[j], window, stride) for j in range(spec.n)]
    zero = None if zero_log is None else [joint_learning(zero_log, j, grads[j], window, stride)
                                          for j in range(spec.n)]
    for lg, jls in ((log, joints), (zero_log, zero)):
        if lg is not None and jls is not None:  # simulate's own "tracking lost" check (simulate/metrics.py)
            lost = joint_metrics(lg)[1]["tracking_lost"]
            for j, jl in enumerate(jls):
                jl.summary["tracking_lost"] = bool(lost[j])
    settings = {"pe_window_s": window, "pe_stride_s": stride, "log_rate_hz": 1.0 / float(log.t[1] - log.t[0]),
                "regressor": "psi = grad sigma_c(l) ldot (57), n = psi/(psi'psi + 1); Gram matrices of n n' "
                             "(run average, and windows of pe_window_s every pe_stride_s); eigenvalues by Jacobi",
                "drift": "||w_c(t_end) - w_c(0)||, relative to ||w_c(0)||; path = sum of ||w_c(t_k+1) - w_c(t_k)|| "
                         "at the logged samples, its share from steps starting outside the collision windows "
                         "[t0, t0 + D + collision_window_post_s]"}
    return Learning(log, joints, zero_log, zero, settings)


def _zero_w_c0(kind: str, names: tuple[str, ...], values: np.ndarray) -> np.ndarray:
    """``make_scenario(edit_params=...)``: the controller's ŵ_c(0) parameters ``j<i>_w_c0_<k>`` set to 0."""
    out = np.array(values, dtype=float)
    if kind == "controller":
        out[[k for k, name in enumerate(names) if "_w_c0_" in name]] = 0.0
    return out


def for_simulate(spec: Spec, duration: float | None, log: SimulationLog, precision: str = "double",
                 log_every: int = 4) -> Learning:
    """The learning of ``simulate``'s proposed run ``log`` and of one more run, the same with ŵ_c(0) = 0 (the
    parameters of ``critic_init = "zero"`` in the same compiled library); none when the spec already starts
    from 0. ``settings["zero_init_run"]`` records which (for metrics.json's settings)."""
    from mrm_codegen.simulate.divergence import SimulationDiverged
    from mrm_codegen.simulate.runs import run_scenario
    from mrm_codegen.simulate.scenario import make_scenario

    zero_log = None
    if spec.interpretation.critic_init == "zero":
        record: dict[str, Any] = {"run": None, "why": "the spec's critic_init is already 'zero': the proposed run "
                                                      "is the zero-initialised run"}
    else:
        record = {"run": "proposed_zero_init", "method": "proposed", "critic_init": "zero",
                  "how": "the proposed run's scenario (same seed, plant, sensors, precision) with every "
                         "j<i>_w_c0_<k> parameter set to 0, the same compiled library"}
        try:
            zero_log = run_scenario(make_scenario(spec, "proposed", duration, edit_params=_zero_w_c0), "c",
                                    log_every, None, precision)
        except SimulationDiverged as exc:
            record["diverged"] = exc.divergence.as_json()
    out = analyse(spec, log, zero_log)
    out.settings["zero_init_run"] = record
    return out


# --------------------------------------------------------------------------------------------------
# table2.md


def _g(v: Any, fmt: str = "{:.3g}") -> str:
    return "—" if v is None else fmt.format(v)


def _pct(v: Any) -> str:
    return "—" if v is None else f"{100 * v:.3g} %"


def learning_markdown(summary: dict[str, Any], duration: float) -> str:
    """The "Critic learning" section of table2.md from metrics.json's ``learning`` entry."""
    heads = ["run", "joint", "‖ŵ_c(0)‖", "‖ŵ_c(end)‖", "‖ŵ_c(end) − ŵ_c(0)‖", "relative drift",
             "path outside collision windows", "time outside collision windows", "λ_min / λ_max of the run's Gram",
             "β_PE (windows)", "PE?", "median ‖ψ‖", "median m", "mean \\|e\\| [rad]", "max \\|e\\| [rad]"]
    lines = ["", "## Critic learning (proposed method; docs/simulation.md, docs/conditions.md §3)", "",
             f"The critic weights ŵ_ic of (57) over the {duration:g}-s run, and the excitation of their normalised "
             f"regressor n = ψ/(ψᵀψ + 1), ψ = ∇σ_c(l) l̇: eigenvalues of the Gram matrix of n averaged over the run "
             f"and over windows of {summary['pe_window_s']:g} s (β_PE: the smallest windowed λ_min). "
             "\"PE? no\": β_PE below 64·eps·N_c·λ_max, not distinguishable from 0 in float64 (a run-averaged Gram "
             "of full rank is not persistence of excitation). The path is Σ‖Δŵ_c‖ over the 1-kHz log; the "
             "collision windows are the pulses plus 1 s. mean/max \\|e\\|: the run's plant-truth tracking.", "",
             "| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    runs = [("proposed", "proposed")]
    if "proposed_zero_init" in summary:
        runs.append(("proposed_zero_init", "proposed, ŵ_c(0) = 0"))
    for key, label in runs:
        for j, s in summary[key].items():
            lines.append("| " + " | ".join([
                label, j[5:], _g(s["norm_w_c_start"]), _g(s["norm_w_c_end"]), _g(s["drift"]),
                _pct(s["relative_drift"]), _pct(s["path_share_outside_collisions"]),
                _pct(s["time_share_outside_collisions"]),
                f"{_g(s['gram_run_lambda_min'])} / {_g(s['gram_run_lambda_max'])}", _g(s["beta_pe_windowed"]),
                {True: "yes", False: "no", None: "—"}[s["pe_windowed"]], _g(s["median_norm_psi"]), _g(s["median_m"]),
                _g(s["mean_abs_e"]), _g(s["max_abs_e"]) + (" (**tracking lost**)" if s.get("tracking_lost") else "")])
                         + " |")
    for j, s in summary["proposed"].items():
        lines.append("")
        t_out = s["time_share_outside_collisions"]
        rank = ("spans all N_c directions" if s["gram_run_full_rank"]
                else "does not span all N_c directions at working precision")
        moved = (f"ŵ_c moves by {_pct(s['relative_drift'])} of ‖ŵ_c(0)‖ = {_g(s['norm_w_c_start'])} in "
                 f"{duration:g} s (at most {_pct(s['max_relative_change'])})" if s["relative_drift"] is not None else
                 f"ŵ_c starts at 0 (the spec's critic_init) and ends at ‖ŵ_c‖ = {_g(s['norm_w_c_end'])} after "
                 f"{duration:g} s")
        lines.append(f"Joint {j[5:]}: {moved}; "
                     f"{_pct(s['path_share_outside_collisions'])} of its path lies outside the collision windows, "
                     f"which take {_pct(None if t_out is None else 1 - t_out)} of the run. Over the whole run the "
                     f"regressor {rank} (λ_min/λ_max = {_g(s['gram_run_lambda_min'])}/"
                     f"{_g(s['gram_run_lambda_max'])}); in {summary['pe_window_s']:g}-s windows β_PE = "
                     f"{_g(s['beta_pe_windowed'])}: {'' if s['pe_windowed'] else 'not '}persistently exciting. The "
                     f"normalisation of (57) divides each step by m², median m = {_g(s['median_m'])}.")
        z = summary.get("proposed_zero_init", {}).get(j)
        if z is not None:
            lines.append("")
            lines.append(f"Joint {j[5:]} with ŵ_c(0) = 0: ‖ŵ_c(end)‖ = {_g(z['norm_w_c_end'])} "
                         f"({_g(z['norm_w_c_end'] / s['norm_w_c_start'] if s['norm_w_c_start'] else None)} × the "
                         f"spec's ‖ŵ_c(0)‖), mean \\|e\\| {_g(z['mean_abs_e'])} rad (spec's ŵ_c(0): "
                         f"{_g(s['mean_abs_e'])}), max \\|e\\| {_g(z['max_abs_e'])} rad ({_g(s['max_abs_e'])})"
                         + ("; **tracking lost** (simulate/metrics.py)." if z.get("tracking_lost") else "."))
    return "\n".join(lines) + "\n"
