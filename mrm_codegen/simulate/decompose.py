"""Metrics that decompose the disagreements with the paper (issue 21, item 3; docs/simulation.md "Metrics").

Per method and joint, beside the Table 2 metrics of :mod:`.metrics` (same windows, plant truth unless said):

* ``steady_p99_abs_edot``: the 99th percentile of |ė| over the steady samples (t ≥ 5 s, outside every
  collision window) — the steady level without its rarest excursions;
* ``steady_max_abs_edot_outside_reversals``: the steady max |ė| without the samples within
  :data:`REVERSAL_WINDOW_S` of a velocity reversal of the reference (a sign change of q̇_d), where the
  exact sgn of the Coulomb compensation switches (docs/simulation.md, Acceptance);
* ``mean_abs_edot_over_mean_abs_e_per_s``: mean |ė| / mean |e| [1/s], beside the design's α_e of (24)
  (``alpha_e_per_s``): for l = ė + α_e e held small, |ė| ≈ α_e |e|;
* the same three from the sensors (``sensors``: e from the link encoder, ė from the velocity estimate x_i2);
* ``recovery_into_paper_bound_s``: after each pulse, the settling time (as ``collision_recovery_s``, 0.1 s
  dwell, 1-s window) into the paper's *fixed* Section IV bounds (``paper_bound``) instead of the run's own
  steady band: into both bounds, the |e| bound alone and the |ė| bound alone, worst over the pulses; with
  ``not_recovered_into_paper_bound`` the number of pulses after which that did not happen within the window;
* ``tau_F_error_bias_Nm``, ``tau_F_error_spread_Nm``: mean and standard deviation (ddof 0) of τ̂_F − τ_J over
  the run, so that bias² + spread² = RMS² (``torque_estimate_rms_Nm``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate.log import SimulationLog

REVERSAL_WINDOW_S = 0.5  # ± around each velocity reversal of the reference
PERCENTILE = 99.0
#: the three recoveries: (name, uses the |e| bound, uses the |ė| bound)
RECOVERIES = (("e_and_edot", True, True), ("e", True, False), ("edot", False, True))


def reversal_times(t: np.ndarray, qd_d: np.ndarray) -> np.ndarray:
    """Times of the sign changes of one joint's q̇_d: the first sample at or past each crossing of zero."""
    s = np.sign(qd_d)
    nz = np.flatnonzero(s != 0)
    if nz.size < 2:
        return np.zeros(0)
    change = nz[1:][s[nz[1:]] != s[nz[:-1]]]  # a nonzero sample of the other sign than the previous nonzero one
    prev = nz[:-1][s[nz[1:]] != s[nz[:-1]]]
    # the crossing's first sample: the zero sample after ``prev`` if there is one, else the sign change itself
    return np.array([t[p + 1] if p + 1 < c else t[c] for p, c in zip(prev, change, strict=True)])


def reversal_mask(t: np.ndarray, times: np.ndarray, window: float = REVERSAL_WINDOW_S) -> np.ndarray:
    m = np.zeros(len(t), dtype=bool)
    for tr in times:
        m |= np.abs(t - tr) <= window
    return m


def _f(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _edot_shape(e: np.ndarray, edot: np.ndarray, steady: np.ndarray,
                outside: np.ndarray) -> dict[str, float | None]:
    ae, aed = np.abs(e), np.abs(edot)
    mean_e = float(np.mean(ae))
    return {
        "steady_p99_abs_edot": _f(np.percentile(aed[steady], PERCENTILE)) if steady.any() else None,
        "steady_max_abs_edot_outside_reversals": _f(aed[steady & outside].max()) if (steady & outside).any()
        else None,
        "mean_abs_edot_over_mean_abs_e_per_s": _f(np.mean(aed) / mean_e) if mean_e > 0 else None,
    }


def paper_recovery(log: SimulationLog, bound: tuple[float, float]
                   ) -> tuple[dict[str, list[float]], dict[str, list[int]]]:
    """Worst settling time into the fixed bounds (|e| < bound[0], |ė| < bound[1]) and the pulses not
    recovered within the window, per joint, for each of :data:`RECOVERIES` (``{}`` without collisions)."""
    n = log.q.shape[1]
    worst: dict[str, list[float]] = {}
    missed: dict[str, list[int]] = {}
    if not log.collisions:
        return {}, {}
    for name, use_e, use_ed in RECOVERIES:
        be = np.full(n, bound[0] if use_e else np.inf)
        bed = np.full(n, bound[1] if use_ed else np.inf)
        rec = mx.recovery_times(log, be, bed)
        worst[name] = [float(rec[:, j].max()) for j in range(n)]
        missed[name] = [int(np.sum(rec[:, j] >= mx.POST_S - 1e-9)) for j in range(n)]
    return worst, missed


def decomposition(log: SimulationLog, alpha_e: Sequence[float], bound: tuple[float, float],
                  bound_of: str) -> dict[str, Any]:
    """The per-joint decomposition metrics of the module docstring, with the reversal times (``reversals_s``).
    ``bound`` is the paper's (|e|, |ė|) bound that applies to the method (``bound_of`` names whose)."""
    n = log.q.shape[1]
    steady = mx.steady_mask(log)
    worst, missed = paper_recovery(log, bound)
    has_tau = "j1_tau_F_hat" in log.diag_names and "tauF" not in log.settings.get("ablations", [])
    sensors = "j1_e" in log.diag_names and "j1_edot" in log.diag_names
    out: dict[str, Any] = {}
    for j in range(n):
        rev = reversal_times(log.t, log.qd_d[:, j])
        outside = ~reversal_mask(log.t, rev)
        rec: dict[str, Any] = {**_edot_shape(log.e[:, j], log.edot[:, j], steady, outside),
                               "sensors": _edot_shape(log.diag_of("e", j), log.diag_of("edot", j), steady,
                                                      outside) if sensors else None,
                               "alpha_e_per_s": float(alpha_e[j]),
                               "paper_bound": {"abs_e_rad": bound[0], "abs_edot_rad_s": bound[1], "of": bound_of},
                               "recovery_into_paper_bound_s": {k: v[j] for k, v in worst.items()} or None,
                               "not_recovered_into_paper_bound": {k: v[j] for k, v in missed.items()} or None,
                               "tau_F_error_bias_Nm": None, "tau_F_error_spread_Nm": None,
                               "reversals_s": [float(x) for x in rev]}
        if has_tau:
            err = log.diag_of("tau_F_hat", j) - log.tau_J[:, j]
            rec["tau_F_error_bias_Nm"], rec["tau_F_error_spread_Nm"] = _f(np.mean(err)), _f(np.std(err))
        out[f"joint{j + 1}"] = rec
    return out
