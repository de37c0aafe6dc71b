"""Sampled conditions on synthetic logs with known answers: (48), (B4)-(B5), PE, Properties 2-3."""

from __future__ import annotations

import math

import numpy as np
import pytest
from verify_cases import replace_spec, synthetic_log

from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.trajectory import (
    TrajectoryData,
    condition_48,
    condition_pe,
    conditions_b4_b5,
    property_sampled,
)
from mrm_codegen.verify.verdict import Verdict

T = 2.5e-4


@pytest.fixture(scope="module")
def model(reference_model):
    return reference_model  # the session's (tests/conftest.py), shared with the other verify modules


def _t(duration: float) -> np.ndarray:
    return np.arange(int(round(duration / T))) * T


def _grad_even_basis(l: np.ndarray, s: float, b: float, n: int) -> np.ndarray:
    """∇σ_c of the even basis (A13), written independently of the IR: d/dl [e^{-(l-c)²/b} + e^{-(l+c)²/b}]."""
    c = s * np.arange(n)
    L = l[:, None]
    return -2 * (L - c) / b * np.exp(-((L - c) ** 2) / b) - 2 * (L + c) / b * np.exp(-((L + c) ** 2) / b)


def test_b4_b5_fail_where_ldot_vanishes(model):
    t = _t(4.0)
    l = 0.01 * np.sin(t)
    log = synthetic_log(model, t, diag_l_0=l, diag_l_1=l, diag_ldot_0=0.01 * np.cos(t), diag_ldot_1=0.01 * np.cos(t))
    conds = conditions_b4_b5(model, log, TrajectoryData(t))
    assert all(c.verdict is Verdict.DISPROVED for c in conds)
    c = conds[0]
    assert c.details["ldot_sign_changes"] == 1 and c.details["first_sign_change_s"] == pytest.approx(math.pi / 2,
                                                                                                     abs=T)
    assert "ldot = 0" in c.remedy


def test_b4_b5_bounds_match_independent_formula(model, reference_spec):
    t = _t(2.0)
    l = 0.05 * np.sin(3 * t)
    ldot = 0.02 + 0.01 * np.sin(t)  # never zero
    log = synthetic_log(model, t, diag_l_0=l, diag_ldot_0=ldot, diag_l_1=l, diag_ldot_1=ldot)
    data = TrajectoryData(t)
    conds = {c.id: c for c in conditions_b4_b5(model, log, data)}
    assert conds["B4-printed[j1]"].verdict is Verdict.SAMPLED and conds["B5-printed[j1]"].verdict is Verdict.SAMPLED
    g = _grad_even_basis(l, reference_spec.critic.scale, reference_spec.critic.width, 5)
    m = np.sum((g * ldot[:, None]) ** 2, axis=1) + 1
    B = 1 / (1.2e-5 * 100)
    np.testing.assert_allclose(data.b4[0], 4 * 1.0**2 * ldot**2 / (B**2 * m**2), rtol=1e-12)
    np.testing.assert_allclose(data.b5[0], 4 * 1.9**2 * ldot**2 / m**2, rtol=1e-12)
    assert conds["B5-printed[j1]"].margin == pytest.approx(float(np.min(data.b5[0])), rel=1e-12)


def test_pe_level_sampled_and_matches_direct_window(model, reference_spec):
    t = _t(6.0)
    l = 0.25 * np.sin(2.3 * t) * np.cos(0.7 * t)
    ldot = 0.25 * (2.3 * np.cos(2.3 * t) * np.cos(0.7 * t) - 0.7 * np.sin(2.3 * t) * np.sin(0.7 * t))
    log = synthetic_log(model, t, diag_l_0=l, diag_ldot_0=ldot, diag_l_1=l, diag_ldot_1=ldot)
    data = TrajectoryData(t)
    c = condition_pe(model, log, data)[0]
    assert c.verdict is Verdict.SAMPLED and c.margin > 0
    # the window ending at the reported minimum, summed directly
    k_end = int(round(c.details["t_of_min_s"] / T))
    w = int(round(2.0 / T))
    g = _grad_even_basis(l, reference_spec.critic.scale, reference_spec.critic.width, 5)
    psi = g * ldot[:, None]
    n = psi / (np.sum(psi**2, axis=1) + 1)[:, None]
    win = n[k_end - w + 1:k_end + 1]
    G = win.T @ win / w
    assert np.linalg.eigvalsh(G)[0] == pytest.approx(c.margin, rel=1e-6)


def test_pe_fails_at_working_precision_in_steady_tracking(model):
    t = _t(3.0)
    l = 1e-4 * np.sin(t)  # l ~ 0 (steady tracking): every direction but one is invisible
    log = synthetic_log(model, t, diag_l_0=l, diag_ldot_0=1e-4 * np.cos(t), diag_l_1=l, diag_ldot_1=1e-4 * np.cos(t))
    c = condition_pe(model, log, TrajectoryData(t))[0]
    assert c.verdict is Verdict.UNKNOWN and c.remedy


@pytest.mark.parametrize(("factor", "verdict"), [(2.0, Verdict.SAMPLED), (0.5, Verdict.DISPROVED)])
def test_48_against_known_derivatives(model, factor, verdict):
    """N = q̈ when x_2 = τ̂_F = u = ν̂ = 0 (φ = 0, ŵᵀσ = 0): N = a sin(ωt), sup|Ṅ| = aω, sup|N̈| = aω²."""
    t = _t(2.0)
    a, w = 3.0, 40.0
    qdd = np.stack([a * np.sin(w * t)] * 2, axis=1)
    beta = 350.0
    exact_bound = a * w + a * w**2 / beta
    spec = model.spec
    eta = factor * exact_bound
    m = ControllerModel(replace_spec(spec, gains__eta_iv1=(eta, eta)))
    conds = condition_48(m, synthetic_log(m, t, qdd=qdd), TrajectoryData(t))
    c = conds[0]
    assert c.verdict is verdict
    # divided differences are lower bounds of the sups and converge to them as h -> 0
    assert c.details["sup_N_dot_lower"] <= a * w and c.details["sup_N_dot_lower"] == pytest.approx(a * w, rel=1e-3)
    assert c.details["sup_N_ddot_lower"] <= a * w**2 * (1 + 1e-6)
    assert c.details["bound_lower"] == pytest.approx(exact_bound, rel=1e-3)


@pytest.mark.parametrize(("err", "verdict"), [(0.2, Verdict.SAMPLED), (0.2 * (1 + 1e-9), Verdict.DISPROVED)])
def test_property3_die_boundary(model, err, verdict):
    t = _t(0.5)
    log = synthetic_log(model, t, tau_J=np.full((len(t), 2), err))
    c = next(c for c in property_sampled(model, log) if c.id == "P3-die[j1]")
    assert c.verdict is verdict


def test_property2_idc(model):
    t = _t(0.5)
    small = synthetic_log(model, t, qdd=np.full((len(t), 2), 100.0))
    big = synthetic_log(model, t, qdd=np.full((len(t), 2), 3e5))
    get = lambda log: next(c for c in property_sampled(model, log) if c.id == "P2-IDC[j2]")  # noqa: E731
    c = get(small)
    assert c.verdict is Verdict.SAMPLED
    assert c.details["rows"][0]["max"] == pytest.approx(1.2e-5 * math.cos(0.01) * 100, rel=1e-9)
    assert get(big).verdict is Verdict.DISPROVED


def test_diverged_run_is_unknown_not_a_verdict(model):
    """NaN compares False both ways: a diverged run must give UNKNOWN, never SAMPLED."""
    from mrm_codegen.verify.trajectory import trajectory_conditions

    t = _t(0.5)
    qdd = np.zeros((len(t), 2))
    qdd[1000:] = np.nan
    conds, _ = trajectory_conditions(model, synthetic_log(model, t, qdd=qdd))
    assert conds and all(c.verdict is Verdict.UNKNOWN for c in conds)
    assert "non-finite" in conds[0].assumptions[0]
