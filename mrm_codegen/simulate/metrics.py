"""Table 2 metrics and the issue's steady-state / recovery measures, from plant ground truth.

Definitions (docs/simulation.md):
* e = q − q_d and ė = q̇ − q̇_d are the *true* errors (plant state), not the quantised measurements;
* means are over the whole run (Table 2 gives no window; docs/baseline.md);
* "steady": t ≥ :data:`STEADY_START_S` and outside every collision window [t0, t0 + D + :data:`POST_S`];
  the steady band of a joint is (steady max |e|, steady max |ė|);
* recovery after a pulse: the time from the pulse's end until |e| and |ė| of the joint are inside the
  steady band and stay inside for :data:`DWELL_S` (settling time with a dwell, so that an isolated later
  sample at the band's edge does not count as "not recovered"). If that does not happen before the window
  closes the value is :data:`POST_S` (flagged in ``checks``: the errors were still out of the band, and
  the tail after the window then counts as steady and inflates the band);
* torque-estimate error: RMS of τ̂_F − τ_J over the run (τ_J = the joint torque sensor, ground truth);
* tracking lost (a check, not a metric): the largest |e| of the run exceeds the reference's amplitude |A_i|
  (E23, the spec's ``reference.amplitude``; not the range a shortened run happens to cover), i.e. the error is
  as large as the motion it should follow. A log built by hand without the amplitude falls back to half
  the range of its q_d.

:func:`measured_metrics` gives the same means and steady maxima from what the controller measured: e from
the quantised link encoder, ė from the controller's velocity estimate x_i2 (the paper's platform measured ė
from its encoders too, so these are the closer comparison with its Table 2).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mrm_codegen.simulate.log import SimulationLog

STEADY_START_S = 5.0  # steady window start: past the start-up transient of l(0) = -qd_d(0) (I2)
POST_S = 1.0  # collision window after the pulse end (gaps are >= 3 s, so >= 2 s of each gap stays steady)
DWELL_S = 0.1  # recovery: inside the band for this long (400 controller samples)


def collision_mask(log: SimulationLog, post: float = POST_S) -> np.ndarray:
    m = np.zeros(len(log.t), dtype=bool)
    for t0, dur, _, _ in log.collisions:
        m |= (log.t >= t0) & (log.t <= t0 + dur + post)
    return m


def steady_mask(log: SimulationLog, start: float = STEADY_START_S) -> np.ndarray:
    return (log.t >= start) & ~collision_mask(log)


def steady_band(log: SimulationLog, start: float = STEADY_START_S) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint steady maxima of |e| and |ė| (NaN when no steady sample exists)."""
    m = steady_mask(log, start)
    if not m.any():
        n = log.q.shape[1]
        return np.full(n, np.nan), np.full(n, np.nan)
    return np.abs(log.e[m]).max(axis=0), np.abs(log.edot[m]).max(axis=0)


def recovery_times(log: SimulationLog, band_e: np.ndarray, band_ed: np.ndarray,
                   post: float = POST_S, dwell: float = DWELL_S) -> np.ndarray:
    """(n_pulses, n): settling time after each pulse's end into the band (|e| ≤ band_e and |ė| ≤ band_ed
    for ``dwell`` seconds), ``post`` when that does not happen within the collision window."""
    n = log.q.shape[1]
    dt = log.t[1] - log.t[0] if len(log.t) > 1 else 1.0
    m = max(1, int(round(dwell / dt)))
    out = np.full((len(log.collisions), n), post)
    for k, (t0, dur, _, _) in enumerate(log.collisions):
        t_end = t0 + dur
        w = np.flatnonzero((log.t >= t_end) & (log.t <= t_end + post + dwell))
        for j in range(n):
            inside = ((np.abs(log.e[w, j]) <= band_e[j]) & (np.abs(log.edot[w, j]) <= band_ed[j])).astype(int)
            runs = np.convolve(inside, np.ones(m, dtype=int), "valid")  # runs[i]: samples i..i+m-1 inside
            ok = np.flatnonzero(runs == m)
            if ok.size and log.t[w[ok[0]]] - t_end < post:
                out[k, j] = max(0.0, log.t[w[ok[0]]] - t_end)
    return out


def reference_amplitude(log: SimulationLog) -> np.ndarray:
    """|A_i| of the reference the run followed (half the range of q_d for a log without it)."""
    if log.reference_amplitude is not None:
        return np.abs(np.asarray(log.reference_amplitude, dtype=float))
    return (log.q_d.max(axis=0) - log.q_d.min(axis=0)) / 2


def _none_if_nan(x: float) -> float | None:
    return None if not np.isfinite(x) else float(x)


def joint_metrics(log: SimulationLog) -> tuple[dict[str, dict[str, Any]], dict]:
    """Per-joint metrics (exact keys of issue 4) and method-level checks."""
    n = log.q.shape[1]
    band_e, band_ed = steady_band(log)
    rec = recovery_times(log, band_e, band_ed) if log.collisions and np.all(np.isfinite(band_e)) else None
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
            "steady_max_abs_e": _none_if_nan(band_e[j]),
            "steady_max_abs_edot": _none_if_nan(band_ed[j]),
            "collision_recovery_s": None if rec is None else float(rec[:, j].max()),
            "torque_estimate_rms_Nm": tau_err,
        }
    checks: dict[str, Any] = {"n_collisions": len(log.collisions)}
    max_e = np.abs(log.e).max(axis=0)
    amplitude = reference_amplitude(log)
    checks["max_abs_e"] = [_none_if_nan(x) for x in max_e]
    checks["reference_amplitude"] = [float(a) for a in amplitude]
    # NaN (a diverged state) compares False, so it is not "lost" here; divergence is recorded on its own
    checks["tracking_lost"] = [bool(max_e[j] > amplitude[j]) for j in range(n)]
    if rec is not None:
        checks["recovery_reached_window_end"] = [int(np.sum(rec[:, j] >= POST_S - 1e-9)) for j in range(n)]
        checks["recovery_median_s"] = [float(np.median(rec[:, j])) for j in range(n)]
    checks["u_total_variation_Nm_per_s"] = [float(np.abs(np.diff(log.u[:, j])).sum() / max(log.t[-1], 1e-12))
                                             for j in range(n)]
    peak = collision_mask(log, post=0.0)
    if peak.any():
        checks["max_abs_e_in_pulses"] = [float(np.abs(log.e[peak, j]).max()) for j in range(n)]
        checks["max_abs_u_in_pulses_mNm"] = [float(1e3 * np.abs(log.u[peak, j]).max()) for j in range(n)]
    return out, checks


def measured_metrics(log: SimulationLog) -> dict[str, dict[str, float | None]] | None:
    """Per joint: means over the run and steady maxima of the *measured* errors (the controller's e from the
    link encoder, ė from its velocity estimate x_i2), with the same windows as :func:`joint_metrics`.
    None when the controller logs no such diagnostics."""
    n = log.q.shape[1]
    # the controller's diagnostics e, edot of (24): q_link − q_d and x_i2 − q̇_d
    if "j1_e" not in log.diag_names or "j1_edot" not in log.diag_names:
        return None
    m = steady_mask(log)
    out: dict[str, dict[str, float | None]] = {}
    for j in range(n):
        e, ed = np.abs(log.diag_of("e", j)), np.abs(log.diag_of("edot", j))
        out[f"joint{j + 1}"] = {
            "mean_abs_e": _none_if_nan(float(np.mean(e))),
            "mean_abs_edot": _none_if_nan(float(np.mean(ed))),
            "steady_max_abs_e": _none_if_nan(float(e[m].max())) if m.any() else None,
            "steady_max_abs_edot": _none_if_nan(float(ed[m].max())) if m.any() else None,
        }
    return out


def identity_drift(log: SimulationLog, joint: int) -> np.ndarray:
    """Controller identity I1 (docs/decisions.md) along a run logged at every sample:
    l − e_iv − Σ T B û3 − (l(0) − e_iv(0)); zero up to the discretisation terms of the forward-Euler step."""
    T = log.t[1] - log.t[0]
    B = log.settings["B"][joint]
    l, e_iv, u3 = log.diag_of("l", joint), log.diag_of("e_iv", joint), log.diag_of("u3", joint)
    integral = np.concatenate([[0.0], np.cumsum(T * B * u3[:-1])])
    c = l - e_iv - integral
    return c - c[0]
