"""The controller identity I1 (docs/decisions.md) in its discrete form, for arbitrary measurement sequences.

Substituting (32), (36), (50) and u_iv = φ_i + B_i u_i gives, in continuous time,
x̂̇_iv = ẍ_id − α_ie ė_i + B_i û_i3 (velocity state), hence l − e_iv − ∫B û3 = const.
With forward Euler the per-sample form is exact algebra:
    x̂_iv[k+1] − x̂_iv[k] = T (q̈_d[k] − α_ie ė_i[k] + B_i û_i3[k]),
whatever the plant does, as long as u is not saturated and u2 uses the same δ_iv as (36) (E4).
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from tests_paths import SPECS

from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.controller import build_init, build_step
from mrm_codegen.symbolic.evaluate import Evaluator
from mrm_codegen.symbolic.layout import DIAG, Structure
from mrm_codegen.symbolic.parameters import param_values

EPS = np.finfo(float).eps


@cache
def _setup(identifier_state: str, u2_sgn: bool, ldot_source: str = "measured"):
    spec = load_spec(SPECS / "reference.toml")
    spec = dataclasses.replace(
        spec,
        interpretation=dataclasses.replace(spec.interpretation, identifier_state=identifier_state, u2_sgn=u2_sgn,
                                           ldot_source=ldot_source),
        model=dataclasses.replace(spec.model, u_max=(1e9,) * spec.n),  # no saturation: I1 needs the unsaturated u
    )
    st_ = Structure.from_spec(spec)
    step = build_step(st_)
    return spec, st_, Evaluator(build_init(st_)), Evaluator(step), np.array(param_values(spec))


# per sample: link angle, motor-vs-link offset, motor torque, q_d, qd_d, qdd_d (arbitrary, not a plant)
meas_seq = st.lists(
    st.tuples(st.floats(-0.5, 0.5), st.floats(-1e-3, 1e-3), st.floats(-0.3, 0.3), st.floats(-0.5, 0.5),
              st.floats(-0.2, 0.2), st.floats(-0.05, 0.05)),
    min_size=3, max_size=12)


def _run(identifier_state: str, u2_sgn: bool, samples, ldot_source="measured"):
    spec, st_, init, step, p = _setup(identifier_state, u2_sgn, ldot_source)
    n = spec.n
    T = spec.controller.sample_period
    gear = spec.model.gear[0]
    idx = {name: k for k, (name, _, _) in enumerate(DIAG)}
    nd = len(DIAG)
    per = st_.state_size_per_joint()
    rows = []
    x = None
    for q, dtheta, tau, qd, vd, ad in samples:
        meas = np.array([v for j in range(n) for v in (q * (j + 1) / n, gear * (q + dtheta), tau)])
        ref = np.array([v for j in range(n) for v in (qd, vd * (1 - 0.3 * j), ad)])
        if x is None:
            (x,) = init(meas, ref, p)
        u, xn, d = step(x, meas, ref, p)
        rows.append((x.copy(), xn.copy(), d.copy(), ref.copy()))
        x = xn
    out = []
    for j in range(n):
        B = 1.0 / (spec.model.motor_inertia[j] * spec.model.gear[j])
        a_e = spec.gains.alpha_e[j]
        for xk, xn, d, ref in rows:
            xh, xh1 = xk[j * per], xn[j * per]
            dj = d[j * nd:(j + 1) * nd]
            rhs = T * (ref[3 * j + 2] - a_e * dj[idx["edot"]] + B * dj[idx["u3"]]) if identifier_state == "velocity" \
                else T * B * dj[idx["u3"]]
            # rounding: x̂̇ = nn + u_iv + δ_iv sums terms of size ~ B|u| that cancel to ~|q̈_d|; a few dozen
            # roundings of that magnitude, times T
            scale = T * (B * (abs(dj[idx["u1"]]) + abs(dj[idx["u2"]]) + abs(dj[idx["u3"]]))
                         + abs(dj[idx["nu_hat"]]) + 1.0)
            out.append((xh1 - xh, rhs, scale))
    return out


@ci_examples(25)
@given(meas_seq)
def test_I1_discrete_velocity_state(samples):
    for lhs, rhs, scale in _run("velocity", True, samples):
        assert abs(lhs - rhs) <= 64 * EPS * scale


@ci_examples(15)
@given(meas_seq)
def test_I1_discrete_filtered_error_state(samples):
    """A1 alternative x_iv := l_i: then x̂̇_iv = B_i û_i3 exactly."""
    for lhs, rhs, scale in _run("filtered_error", True, samples):
        assert abs(lhs - rhs) <= 64 * EPS * scale


def test_I1_breaks_without_sgn_in_u2():
    """E4: with (71) as printed the sgn integral drifts I1 by T·Ξ_sgn-terms: the test above can fail."""
    samples = [(0.01 * k, 1e-4, 0.1, 0.0, 0.1, 0.0) for k in range(30)]
    worst = max(abs(lhs - rhs) / (64 * EPS * scale) for lhs, rhs, scale in _run("velocity", False, samples))
    assert worst > 1.0
