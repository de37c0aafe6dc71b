"""Sensors of the joint module (docs/plant.md §5): quantisation step sizes and floor semantics, the synthesised
motor encoder (P0: θ_M = γ(q + δ(τ_J)), E7 frame), motor torque = held command (+ noise)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from plant_cases import functions, params, reference, state

from mrm_codegen.symbolic import compliance

LINK_LSB = 2 * math.pi / 2**19  # 19-bit absolute encoder (Section IV)
MOTOR_LSB = 2 * math.pi / (500 * 4)  # 500 lines, x4 quadrature (docs/plant.md §5)


def _torsion(spec, tau, i):
    c = spec.plant.compliance
    g = spec.model.gear[i]
    # δ(τ) = Δq_F(τ) + Δq_W(τ/γ)/γ (4), (8), (11), evaluated directly from the paper's formulas
    dF = math.atan(c.c_F[i] * tau) / (c.c_F[i] * c.e_F10[i])
    dW = math.copysign(1.0, tau) * (1 - math.exp(-c.c_W[i] * abs(tau / g))) / (c.c_W[i] * c.e_W10[i])
    return dF + dW / g


@ci_examples(60)
@given(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-8.0, 8.0), st.floats(-8.0, 8.0))
def test_quantisation_steps_and_floor(q1, q2, t1, t2):
    spec = reference()
    sensors = functions("P0", quantised=True)[2]
    ideal = functions("P0", quantised=False)[2]
    x = state("P0", (q1, q2), (0, 0))
    args = (x, [t1, t2], [0.01, -0.02], [0.0, 0.0], params(spec))
    m, m0 = sensors(*args)[0], ideal(*args)[0]
    for i in range(2):
        qL, th = m[3 * i], m[3 * i + 1]
        # the reading is an integer multiple of the resolution, at most one LSB below the true value
        assert abs(qL / LINK_LSB - round(qL / LINK_LSB)) < 1e-6
        assert abs(th / MOTOR_LSB - round(th / MOTOR_LSB)) < 1e-6
        assert 0.0 <= m0[3 * i] - qL < LINK_LSB * (1 + 1e-9)
        assert 0.0 <= m0[3 * i + 1] - th < MOTOR_LSB * (1 + 1e-9)


@ci_examples(40)
@given(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-10.0, 10.0), st.floats(-3.0, 3.0))
def test_motor_encoder_synthesised_from_compliance(q1, q2, t1, t2):
    """P0: the ideal motor reading is γ(q + δ(τ_J)), so the controller's δ = θ_M/γ − q_L (E7 default)
    is +δ(τ_J) and (13) inverts it to +τ_J (the E7 acceptance test)."""
    spec = reference()
    ideal = functions("P0", quantised=False)[2]
    x = state("P0", (q1, q2), (0, 0))
    m = ideal(x, [t1, t2], [0.0, 0.0], [0.0, 0.0], params(spec))[0]
    for i, (q, tau) in enumerate(((q1, t1), (q2, t2))):
        g = spec.model.gear[i]
        assert math.isclose(m[3 * i + 1], g * (q + _torsion(spec, tau, i)), rel_tol=1e-12, abs_tol=1e-12)
        # the controller's estimate (13) from these readings returns the joint torque
        est = compliance.joint_torque_estimate(m[3 * i + 1] / g - m[3 * i], tau / g, g, spec.model.c_F[i],
                                               spec.model.e_F10[i], spec.model.c_W[i], spec.model.e_W10[i],
                                               math.atan(spec.model.c_F[i] * spec.model.tau_clamp[i]))
        assert math.isclose(float(est), tau, rel_tol=1e-6, abs_tol=1e-6)


def test_p1_motor_encoder_is_the_elastic_motor_angle():
    spec = reference()
    ideal = functions("P1", quantised=False)[2]
    x = state("P1", (0.2, -0.1), (0, 0), (0, 0), (4.0, -1.5))
    m = ideal(x, [99.0, 99.0], [0.0, 0.0], [0.0, 0.0], params(spec))[0]  # τ_J input is ignored in P1
    for i, (q, tau) in enumerate(((0.2, 4.0), (-0.1, -1.5))):
        assert math.isclose(m[3 * i + 1], spec.model.gear[i] * (q + _torsion(spec, tau, i)), rel_tol=1e-12)


def test_motor_torque_is_the_held_command_plus_noise():
    spec = reference()
    sensors = functions("P0")[2]
    m = sensors(state("P0", (0, 0), (0, 0)), [0, 0], [0.03, -0.07], [0.001, -0.002], params(spec))[0]
    np.testing.assert_allclose(m[2::3], [0.031, -0.072], rtol=0, atol=1e-15)
