"""The "existing method" baseline (docs/baseline.md B1) and its k_r tuning."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from closed_loop_cases import perturbations
from hypothesis import given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from plant_cases import reference

from mrm_codegen.simulate.baseline_tuning import target_ratio, tune_baseline
from mrm_codegen.simulate.closed_loop import run_closed_loop
from mrm_codegen.symbolic import baseline, basis
from mrm_codegen.symbolic.layout import Structure

# its closed loops run through the compiled loop (run_closed_loop's default): not in the quick tier
pytestmark = pytest.mark.compile


@ci_examples(50)
@given(st.floats(-1.0, 1.0), st.floats(1e-3, 1.0), st.floats(1e-4, 1.0))
def test_robust_term_is_saturated_linear(l, k_r, phi):
    v = float(baseline.robust_switching_term(sp.Float(l), sp.Float(k_r), sp.Float(phi)))
    expect = -k_r * max(-1.0, min(1.0, l / phi))
    assert math.isclose(v, expect, rel_tol=1e-12, abs_tol=1e-15)
    assert abs(v) <= k_r * (1 + 1e-12)


def test_baseline_has_no_identifier_and_no_p_player():
    st_ = Structure.from_spec(reference())
    step = baseline.build_baseline_step(st_)
    names = {a.target.name for a in step.body}
    assert not any("sigma_iv" in n or "e_iv" in n or "xi" in n or "p_critic" in n for n in names)
    assert {"(13)", "(32)", "(57)", "(64)", "docs/baseline.md B1"} <= set(step.equations)
    # the critic's initial weights are the no-p-player HJB fit: its gradient is 2 P l, P = √(QR)/B
    spec = reference()
    pv = baseline.baseline_param_values(spec, [0.1, 0.1])
    assert len(pv) == step.port("params").size
    names = [s.name for s in step.port("params").signals]
    lsym = sp.Symbol("l", real=True)
    c = spec.critic
    grad = sp.lambdify(lsym, basis.gradient(basis.critic_basis(lsym, spec.interpretation.critic_basis,
                                                               c.n_hidden, c.scale, c.width), lsym))
    grid = np.linspace(-c.fit_range, c.fit_range, 41)
    for j in range(spec.n):
        w = np.array([pv[names.index(f"j{j + 1}_w_c0_{k}")] for k in range(c.n_hidden)])
        B = 1.0 / (spec.model.motor_inertia[j] * spec.model.gear[j])
        P = math.sqrt(spec.cost.Q[j] * spec.cost.R[j]) / B
        fit = np.array([np.dot(w, np.array(grad(x), dtype=float)) for x in grid])
        # a 5-neuron Gaussian fit of a line on |l| <= fit_range: within 5 % of its end value, and exactly
        # odd (the even basis), so the sign of the slope is right everywhere
        assert np.max(np.abs(fit - 2 * P * grid)) <= 0.05 * 2 * P * c.fit_range
        assert np.all(np.sign(fit[grid != 0]) == np.sign(grid[grid != 0]))


@pytest.mark.parametrize("edit", perturbations(2), ids=str)
def test_tuning_hits_the_table2_torque_ratio(edit):
    """Short run: the tuned k_r gives mean |u| = Table 2 ratio × proposed mean |u| within 5 % per joint, or
    the target lies in a jump of mean |u| (onset of chattering): then the bisection bracket is < 0.1 %
    wide in k_r and the achieved value is the side closer to the target. Over this machine's parameters and
    perturbations of a few ulp (tests/closed_loop_cases.py; every run of the tuning is another chaotic draw).
    Measured over 7 cases: both joints matched on all; joint 1 within 1.2 % of its target, joint 2 in a jump
    (10-13 % below, bracket 8.4e-4: ten bisections of one grid step, (1000^(1/8))^(1/1024) - 1)."""
    spec = reference()
    t = tune_baseline(spec, 3.0, None, edit_params=edit)
    assert all(t.matched)
    for i in range(2):
        assert math.isclose(t.target_mean_abs_u[i], target_ratio(i) * t.proposed_mean_abs_u[i], rel_tol=1e-12)
        lo, hi = t.bracket[i]
        close = math.isclose(t.achieved_mean_abs_u[i], t.target_mean_abs_u[i], rel_tol=0.05)
        assert close or hi / lo - 1 < 1e-3, (t, i)
        assert lo <= t.gains[i] <= hi
    log = run_closed_loop(spec, "baseline", duration=3.0, baseline_gains=t.gains, log_every=4, edit_params=edit)
    np.testing.assert_allclose(np.abs(log.u).mean(axis=0), t.achieved_mean_abs_u, rtol=1e-12)
    assert np.all(np.isfinite(log.q))
