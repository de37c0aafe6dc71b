"""Table 2 metrics and the issue's steady-state / recovery measures, from plant ground truth.

Definitions (docs/simulation.md):
* e = q − q_d and ė = q̇ − q̇_d are the *true* errors (plant state), not the quantised measurements;
* means are over the whole run (Table 2 gives no window; notes §4);
* "steady": t ≥ :data:`STEADY_START_S` and outside every collision window [t0, t0 + D + :data:`POST_S`];
* recovery after a pulse: the time from the pulse's end until |e| and |ė| of the joint are inside the
  steady band of the *collision-free* run of the same method (its steady maxima) and stay there for
  :data:`DWELL_S`; a pulse whose errors do not settle before the next pulse (or the run's end) counts
  with the time available (censored, reported in ``checks``);
* torque-estimate error: RMS of τ̂_F − τ_J over the run (τ_J = the joint torque sensor, ground truth).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mrm_codegen.simulate.log import SimulationLog

STEADY_START_S = 5.0  # notes §6.2: "max is taken after 5 s"
POST_S = 1.0  # collision window after the pulse end (gaps are >= 3 s, so >= 2 s of each gap stays steady)
DWELL_S = 0.5


def collision_mask(log: SimulationLog, post: float = POST_S) -> np.ndarray:
    m = np.zeros(len(log.t), dtype=bool)
    for t0, dur, _, _ in log.collisions:
        m |= (log.t >= t0) & (log.t <= t0 + dur + post)
    return m


def steady_mask(log: SimulationLog) -> np.ndarray:
    return (log.t >= STEADY_START_S) & ~collision_mask(log)


def _max(x: np.ndarray) -> float | None:
    return float(np.max(np.abs(x))) if x.size else None


def steady_band(clean: SimulationLog) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint steady maxima of |e| and |ė| of a collision-free run."""
    m = clean.t >= STEADY_START_S
    return np.abs(clean.e[m]).max(axis=0), np.abs(clean.edot[m]).max(axis=0)


def recovery_times(log: SimulationLog, band_e: np.ndarray, band_ed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(times (n_pulses, n), censored (n_pulses, n)) after every pulse, for every joint."""
    n = log.q.shape[1]
    P = len(log.collisions)
    dt = log.t[1] - log.t[0] if len(log.t) > 1 else 1.0
    dwell = max(1, int(round(DWELL_S / dt)))
    out, cens = np.zeros((P, n)), np.zeros((P, n), dtype=bool)
    starts = [c[0] for c in log.collisions] + [log.t[-1] + dt]
    for k, (t0, dur, _, _) in enumerate(log.collisions):
        t_end, t_next = t0 + dur, starts[k + 1]
        w = (log.t >= t_end) & (log.t < t_next)
        idx = np.flatnonzero(w)
        for j in range(n):
            inside = (np.abs(log.e[idx, j]) <= band_e[j]) & (np.abs(log.edot[idx, j]) <= band_ed[j])
            # first sample from which `dwell` consecutive samples are inside
            run = np.convolve(inside.astype(int), np.ones(dwell, dtype=int), "valid")
            ok = np.flatnonzero(run == dwell)
            if ok.size:
                out[k, j] = max(0.0, log.t[idx[ok[0]]] - t_end)
            else:
                out[k, j], cens[k, j] = t_next - t_end, True
    return out, cens


def joint_metrics(log: SimulationLog, clean: SimulationLog | None) -> tuple[dict[str, dict[str, Any]], dict]:
    """Per-joint metrics (exact keys of issue 4) and method-level checks."""
    n = log.q.shape[1]
    steady = steady_mask(log)
    rec = cens = None
    if clean is not None and log.collisions:
        rec, cens = recovery_times(log, *steady_band(clean))
    has_tau = "j1_tau_F_hat" in log.diag_names and "tauF" not in log.settings.get("ablations", [])
    out: dict[str, dict[str, Any]] = {}
    for j in range(n):
        tau_err = None
        if has_tau:
            tau_err = float(np.sqrt(np.mean((log.diag_of("tau_F_hat", j) - log.tau_J[:, j]) ** 2)))
        out[f"joint{j + 1}"] = {
            "mean_abs_e": float(np.mean(np.abs(log.e[:, j]))),
            "mean_abs_edot": float(np.mean(np.abs(log.edot[:, j]))),
            "mean_abs_u_mNm": float(1e3 * np.mean(np.abs(log.u[:, j]))),
            "steady_max_abs_e": _max(log.e[steady, j]),
            "steady_max_abs_edot": _max(log.edot[steady, j]),
            "collision_recovery_s": None if rec is None else float(rec[:, j].max()),
            "torque_estimate_rms_Nm": tau_err,
        }
    checks: dict[str, Any] = {"n_collisions": len(log.collisions)}
    if rec is not None:
        checks["recovery_censored"] = [int(c) for c in cens.sum(axis=0)]
        checks["recovery_median_s"] = [float(np.median(rec[:, j])) for j in range(n)]
    u = log.u
    checks["u_total_variation_Nm_per_s"] = [float(np.abs(np.diff(u[:, j])).sum() / max(log.t[-1], 1e-12))
                                             for j in range(n)]
    return out, checks


def identity_drift(log: SimulationLog, joint: int) -> np.ndarray:
    """Controller identity I1 (notes §2.9) along a run logged at every sample:
    l − e_iv − Σ T B û3 − (l(0) − e_iv(0)); zero up to the discretisation terms of §2.9."""
    T = log.t[1] - log.t[0]
    B = log.settings["B"][joint]
    l, e_iv, u3 = log.diag_of("l", joint), log.diag_of("e_iv", joint), log.diag_of("u3", joint)
    integral = np.concatenate([[0.0], np.cumsum(T * B * u3[:-1])])
    c = l - e_iv - integral
    return c - c[0]
