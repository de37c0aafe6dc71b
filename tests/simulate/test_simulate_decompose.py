"""The decomposition metrics (simulate/decompose.py, docs/simulation.md "Metrics") on synthetic logs with
closed-form answers: a sinusoid's 99th percentile, the reversal exclusion window, mean |ė| / mean |e|, the
recovery into the paper's fixed bounds, the τ̂_F error's bias and spread; and the tracking-lost threshold
from the reference's own amplitude."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mrm_codegen.simulate import decompose as dx
from mrm_codegen.simulate import metrics as mx
from mrm_codegen.simulate.log import SimulationLog

DT = 1e-3
BOUND = (2e-3, 1e-3)


def _log(t: np.ndarray, e: np.ndarray, edot: np.ndarray, qd_d: np.ndarray | None = None, collisions=(),
         tau_err: np.ndarray | None = None, amplitude: float | None = 0.5) -> SimulationLog:
    """A one-joint log: q_d = 0.1 t-free offset, q = q_d + e, q̇ = q̇_d + ė; the sensors see 2e and 2ė."""
    col = lambda a: np.asarray(a, dtype=float).reshape(-1, 1)  # noqa: E731
    qd_d = np.ones_like(t) if qd_d is None else qd_d
    q_d = np.cumsum(qd_d) * DT
    tau_J = np.sin(t)
    names = ["j1_e", "j1_edot"] + (["j1_tau_F_hat"] if tau_err is not None else [])
    cols = [2 * e, 2 * edot] + ([tau_J + tau_err] if tau_err is not None else [])
    return SimulationLog(t=t, u=col(np.zeros_like(t)), diag=np.column_stack(cols), diag_names=names,
                         state=np.zeros((len(t), 0)), state_names=[], q=col(q_d + e), qd=col(qd_d + edot),
                         qdd=col(0 * t), tau_J=col(tau_J), d_c=col(0 * t), tau_ext=col(0 * t), q_d=col(q_d),
                         qd_d=col(qd_d), collisions=list(collisions), settings={},
                         reference_amplitude=None if amplitude is None else np.array([amplitude]))


def _decomp(log: SimulationLog) -> dict:
    return dx.decomposition(log, [0.5], BOUND, "proposed")["joint1"]


def test_p99_of_a_sinusoid_and_the_sensors_twice_it():
    """|A sin(2π t)| over whole periods: P(|sin| ≤ x) = (2/π) arcsin x, so the 99th percentile is
    A sin(0.99 π/2); the steady window (t ≥ 5 s) holds 40 whole periods."""
    t = np.arange(0, 45 - DT / 2, DT)
    A = 3e-3
    d = _decomp(_log(t, np.full_like(t, 1e-4), A * np.sin(2 * np.pi * t)))
    assert d["steady_p99_abs_edot"] == pytest.approx(A * math.sin(0.99 * math.pi / 2), rel=1e-4)
    assert d["sensors"]["steady_p99_abs_edot"] == pytest.approx(2 * d["steady_p99_abs_edot"], rel=1e-12)
    assert d["reversals_s"] == []  # q̇_d = 1 never changes sign


def test_ratio_of_the_means_beside_alpha_e():
    """e = 2e-3 constant, ė = 0.01 sin(2π t): mean |ė| = 0.02/π, so the ratio is 10/π 1/s (the sampled mean of
    |sin| is within (π DT)² of 2/π)."""
    t = np.arange(0, 20 - DT / 2, DT)
    d = _decomp(_log(t, np.full_like(t, 2e-3), 0.01 * np.sin(2 * np.pi * t)))
    assert d["mean_abs_edot_over_mean_abs_e_per_s"] == pytest.approx(10 / math.pi, rel=(math.pi * DT) ** 2)
    assert d["alpha_e_per_s"] == 0.5


def test_reversal_window_excludes_only_within_half_a_second():
    """q̇_d = cos(2π t/20): reversals at 5, 15, 25, 35 s. A spike 0.45 s after one is excluded, one 0.55 s
    after another is not; the plain steady max keeps both."""
    t = np.arange(0, 40 - DT / 2, DT)
    edot = np.full_like(t, 1e-4)
    edot[np.argmin(np.abs(t - 15.45))] = 0.5
    edot[np.argmin(np.abs(t - 25.55))] = 0.3
    log = _log(t, np.full_like(t, 1e-5), edot, qd_d=np.cos(2 * np.pi * t / 20))
    d = _decomp(log)
    assert d["reversals_s"] == pytest.approx([5, 15, 25, 35], abs=1.5 * DT)  # the first sample past the crossing
    assert d["steady_max_abs_edot_outside_reversals"] == pytest.approx(0.3)
    assert mx.joint_metrics(log)[0]["joint1"]["steady_max_abs_edot"] == pytest.approx(0.5)
    spikes = np.flatnonzero(edot > 0.1)
    mask = dx.reversal_mask(t, np.array(d["reversals_s"]))
    assert mask[spikes].tolist() == [True, False]
    assert mask.sum() == pytest.approx(4 * 1001, abs=4)  # 4 windows of ±0.5 s at 1 kHz


def test_reversal_times_with_exact_zeros():
    t = np.arange(8.0)
    assert dx.reversal_times(t, np.array([1, 0, 0, -1, -1, 0, 1, 1.0])).tolist() == [1.0, 5.0]
    assert dx.reversal_times(t, np.array([1, 2, 0, 3, -1, -2, -1, 4.0])).tolist() == [4.0, 7.0]


def test_recovery_into_the_paper_bound():
    """After a pulse ending at 10.05 s, e decays as 0.01 exp(−(t − 10.05)/0.2): inside 2e-3 rad from
    0.2 ln 5 s on; |ė| is 5e-3 until 10.5 s, then 5e-4: inside 1e-3 rad/s from 0.45 s on; both: 0.45 s.
    Without the later |ė| drop neither the |ė| bound nor both are reached in the 1-s window."""
    t = np.arange(0, 20 - DT / 2, DT)
    t_end = 10.05
    e = np.where(t < t_end, 0.01, 0.01 * np.exp(-(t - t_end) / 0.2))
    edot = np.where(t < 10.5, 5e-3, 5e-4)
    d = _decomp(_log(t, e, edot, collisions=[(10.0, 0.05, 0, 0.3)]))
    rec, miss = d["recovery_into_paper_bound_s"], d["not_recovered_into_paper_bound"]
    assert rec["e"] == pytest.approx(0.2 * math.log(5), abs=1.5 * DT)
    assert rec["edot"] == pytest.approx(0.45, abs=1.5 * DT) and rec["e_and_edot"] == pytest.approx(0.45, abs=1.5 * DT)
    assert miss == {"e_and_edot": 0, "e": 0, "edot": 0}
    d = _decomp(_log(t, e, np.full_like(t, 5e-3), collisions=[(10.0, 0.05, 0, 0.3)]))
    assert d["recovery_into_paper_bound_s"]["edot"] == mx.POST_S and d["not_recovered_into_paper_bound"]["edot"] == 1
    assert d["recovery_into_paper_bound_s"]["e_and_edot"] == mx.POST_S
    assert d["paper_bound"] == {"abs_e_rad": 2e-3, "abs_edot_rad_s": 1e-3, "of": "proposed"}


def test_torque_estimate_error_bias_and_spread():
    """τ̂_F − τ_J = b + s (−1)^k: mean b, standard deviation s, and b² + s² is the RMS² of metrics.py."""
    t = np.arange(0, 10 - DT / 2, DT)  # an even number of samples
    b, s = -0.15, 0.12
    log = _log(t, np.full_like(t, 1e-5), np.full_like(t, 1e-4), tau_err=b + s * (-1.0) ** np.arange(len(t)))
    d = _decomp(log)
    assert d["tau_F_error_bias_Nm"] == pytest.approx(b, rel=1e-9) and d["tau_F_error_spread_Nm"] == pytest.approx(s)
    rms = mx.joint_metrics(log)[0]["joint1"]["torque_estimate_rms_Nm"]
    assert math.hypot(d["tau_F_error_bias_Nm"], d["tau_F_error_spread_Nm"]) == pytest.approx(rms, rel=1e-9)
    assert _decomp(_log(t, t * 0, t * 0))["tau_F_error_bias_Nm"] is None  # no τ̂_F logged


def test_tracking_lost_threshold_is_the_reference_amplitude():
    """A 4-s run of a 40-s-period reference covers only sin(2π·4/40) = 59 % of the amplitude: the threshold is the
    amplitude (0.5 rad, signed in the spec), not half the covered range; a hand-built log without it falls back."""
    t = np.arange(0, 4, DT)
    e = np.full_like(t, 0.4)  # above half the covered range, below the amplitude
    qd_d = 0.5 * 2 * np.pi / 40 * np.cos(2 * np.pi * t / 40)
    for amp in (0.5, -0.5):
        _, checks = mx.joint_metrics(_log(t, e, 0 * t, qd_d=qd_d, amplitude=amp))
        assert checks["reference_amplitude"] == [0.5] and checks["tracking_lost"] == [False]
    _, fallback = mx.joint_metrics(_log(t, e, 0 * t, qd_d=qd_d, amplitude=None))
    covered = 0.5 * math.sin(2 * math.pi * (4 - DT) / 40)
    assert fallback["reference_amplitude"] == pytest.approx([covered / 2], rel=1e-2)
    assert fallback["tracking_lost"] == [True]
