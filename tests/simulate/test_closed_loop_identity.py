"""The controller identity I1 (docs/decisions.md) along simulated closed-loop runs (compiled path, generated C).

With forward Euler the per-sample identity is exact algebra (u unsaturated, u2 with the sgn integral):
    c[k] := l[k] − e_iv[k] − Σ_{j<k} T B û3[j]
    c[k] − c[0] = [Σ_{j<k} T q̈_d[j] − (q̇_d[k] − q̇_d[0])] + α_e (e[k] − e[0] − Σ_{j<k} T ė[j]).
The second bracket is the only plant-dependent part; for the first-order velocity filter it telescopes
to α_e T (x2[k] − x2[0])/a, a = ωT/(1 + ωT), so |c[k] − c[0]| ≤ α_e (1/ω + T) max|x2| + O(T) reference term:
a bound from the filter, not from the data. (The e term telescopes because Σ T v_raw = q_L[k] − q_L[0].)
The exact identity is a claim about double rounding (1e-10); the filter-lag bound is a property of the
loop and holds for the float32 library too (issue 11 item 5), so that test runs both precisions. Both run over
parameter perturbations (this machine's values and a few ulp off, tests/closed_loop_cases.py): the run they
are checked on is one draw of a chaotic loop, and the claims are about every draw. Measured over 9 cases per
precision (this machine's and 8 perturbations): the bound at most 1.08e-4 (joint 2; 36 % of the 3e-4 its
tightness is held to), the drift at most 0.95 of the bound (it is derived, not fitted: it holds on every draw).
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pytest
from closed_loop_cases import perturbations, with_collisions, without_saturation
from plant_cases import reference

from mrm_codegen.simulate.closed_loop import run_closed_loop
from mrm_codegen.simulate.metrics import identity_drift

# its closed loops run through the compiled loop (run_closed_loop's default): not in the quick tier
pytestmark = pytest.mark.compile

PERTURBATIONS = perturbations(3)


@cache
def _run(precision: str, edit=None):
    spec = without_saturation(with_collisions(start=0.3, gap=(0.4, 0.8)))
    return spec, run_closed_loop(spec, duration=3.0, log_every=1, precision=precision, edit_params=edit)


def _predicted_drift(spec, log, joint):
    """The right-hand side of the discrete identity in the module docstring, from the logged signals."""
    T = spec.controller.sample_period
    a = spec.gains.alpha_e[joint]
    A, w = spec.reference.amplitude[joint], 2 * math.pi / spec.reference.period
    qdd_d = -A * w * w * np.sin(w * log.t)
    e, ed = log.diag_of("e", joint), log.diag_of("edot", joint)
    cum = np.concatenate([[0.0], np.cumsum(T * qdd_d[:-1])])
    cum_ed = np.concatenate([[0.0], np.cumsum(T * ed[:-1])])
    return (cum - (log.qd_d[:, joint] - log.qd_d[0, joint])) + a * (e - e[0] - cum_ed)


@pytest.mark.parametrize("edit", PERTURBATIONS, ids=str)
@pytest.mark.parametrize("joint", [0, 1])
def test_identity_exact_along_run(joint, edit):
    spec, log = _run("double", edit)
    assert len(log.collisions) >= 3
    assert np.max(np.abs(log.diag_of("u_unsat", joint) - log.u[:, joint])) == 0.0  # unsaturated
    # rounding of a 12000-term running sum of O(1e-3) terms: ~1e-13; 1e-10 leaves a margin
    np.testing.assert_allclose(identity_drift(log, joint), _predicted_drift(spec, log, joint), rtol=0, atol=1e-10)


@pytest.mark.parametrize("edit", PERTURBATIONS, ids=str)
@pytest.mark.parametrize("precision", ["double", "single"])
@pytest.mark.parametrize("joint", [0, 1])
def test_identity_drift_bounded_by_filter_lag(precision, joint, edit):
    spec, log = _run(precision, edit)
    T = spec.controller.sample_period
    a = spec.gains.alpha_e[joint]
    omega = 2 * math.pi * spec.controller.velocity_filter_hz
    A, w = spec.reference.amplitude[joint], 2 * math.pi / spec.reference.period
    # forward-Euler sums of the reference: Σ T q̈_d vs q̇_d and Σ T q̇_d vs q_d, each ≤ t T max|derivative|
    ref_term = log.t[-1] * T * abs(A) * (w**3 + a * w**2)
    x2 = log.diag_of("x2", joint)
    bound = a * (1 / omega + T) * np.max(np.abs(x2 - x2[0])) + ref_term
    assert np.max(np.abs(identity_drift(log, joint))) <= bound
    assert bound < 3e-4  # and the bound itself is tight: the identity holds to ~1e-4 rad/s


def test_identity_with_saturation_is_broken():
    """Sanity of the oracle: when u saturates, u_iv uses the applied u, so x̂_iv gains
    Σ T B (u − u_unsat) and the unsaturated identity must fail by exactly that amount."""
    spec = with_collisions(reference(), start=0.2, gap=(0.3, 0.4), amplitude=(0.9, 1.0))
    # u_max = 0.5 Nm below the 0.9-1.0 Nm pulses: the loop must saturate during every pulse
    spec = dataclasses.replace(spec, model=dataclasses.replace(spec.model, u_max=(0.5,) * spec.n))
    log = run_closed_loop(spec, duration=1.5, log_every=1)
    T = spec.controller.sample_period
    checked = 0
    for j in range(spec.n):
        excess = log.u[:, j] - log.diag_of("u_unsat", j)
        if not (np.abs(excess) > 0).any():
            continue
        B = 1.0 / (spec.model.motor_inertia[j] * spec.model.gear[j])
        sat_term = np.concatenate([[0.0], np.cumsum(T * B * excess[:-1])])
        drift, predicted = identity_drift(log, j), _predicted_drift(spec, log, j)
        np.testing.assert_allclose(drift, predicted + sat_term, rtol=0, atol=1e-10)
        assert np.max(np.abs(drift - predicted)) > 1e4 * 1e-10  # the unsaturated identity fails
        checked += 1
    assert checked > 0, "no joint saturated: the test would not check anything"
