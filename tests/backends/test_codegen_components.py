"""The component laws are wired like the step: fed joint i's intermediates of one step sample, each
component reproduces the step's value of the same quantity (both evaluated at 50 digits)."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as hst
from hypothesis_budget import ci_examples

from mrm_codegen.backends import accuracy as acc
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.pipeline.inputs import n_draws, physical_inputs
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.layout import JOINT_PARAMS

SPEC = load_spec(None)
STEP, INIT, COMPS = build_functions(SPEC)
COMP = {f.name: f for f in COMPS}
N_H, N_C = SPEC.identifier.n_hidden, SPEC.critic.n_hidden


def _outputs(fn, inputs):
    return [v for port in acc.mp_evaluate(fn, inputs) for v in port]


def _next(env_out, j, field, size):
    return [env_out[f"state_next.{j}{field}" + (f"_{k}" if size > 1 else "")] for k in range(size)]


@ci_examples(12)
@given(draws=hst.lists(hst.floats(0.0, 1.0), min_size=n_draws(STEP), max_size=n_draws(STEP)))
def test_components_reproduce_the_step(draws):
    assert SPEC.interpretation.utility_u == "u3" and SPEC.interpretation.utility_p == "critic"
    x = [a[0] for a in physical_inputs(STEP, SPEC, np.array([draws]))]
    env = acc.mp_intermediates(STEP, x)
    outs = acc.mp_evaluate(STEP, x)
    for port, vals in zip(STEP.outputs, outs, strict=True):
        for s, v in zip(port.signals, vals, strict=True):
            env[f"{port.name}.{s.name}"] = v
    g = lambda k: float(env[k])  # noqa: E731 - the step's values are exact doubles or rounded once here
    for i in range(SPEC.n):
        j = f"j{i + 1}_"
        jp = [g("T")] + [g(j + name) for name, _, _ in JOINT_PARAMS]
        vec = lambda base, n, j=j: [g(f"{j}{base}_{k}") for k in range(n)]  # noqa: E731
        cases = {
            "torque_estimate": ([[g(j + "q_link"), g(j + "theta_motor"), g(j + "tau_motor")], jp],
                                [env[j + "tau_F_hat"]]),
            "u1": ([[g(j + "x2"), g(j + "tau_F_hat")], [g(j + "q_d"), g(j + "qd_d"), g(j + "qdd_d")], jp],
                   [env[j + "u1"]]),
            "u2": ([vec("w_iv", N_H), vec("sigma_iv", N_H), [g(j + "e_iv"), g(j + "xi_lin"), g(j + "xi_sgn")], jp],
                   [env[j + "u2"]]),
            "u3": ([[g(j + "l")], vec("w_c", N_C), jp], [env[j + "u3_critic"]]),
            "p_hat": ([[g(j + "l")], vec("w_c", N_C), jp], [env[j + "p_critic"]]),
            "grad_sigma_c": ([[g(j + "l")], jp], [env[f"{j}grad_sigma_c_{k}"] for k in range(N_C)]),
            "w_iv_update": ([vec("w_iv", N_H), vec("dsigma_iv", N_H), [g(j + "xhat_dot"), g(j + "e_iv")], jp],
                            _next(env, j, "w_iv", N_H)),
            "w_c_update": ([vec("w_c", N_C), [g(j + "l"), g(f"diag.{j}ldot"), g(j + "u3_critic"),
                                              g(j + "p_critic")], jp], _next(env, j, "w_c", N_C)),
            "w_a_update": ([vec("w_a", N_C), vec("w_c", N_C), [g(j + "l")], jp], _next(env, j, "w_a", N_C)),
            "w_p_update": ([vec("w_p", N_C), vec("w_c", N_C), [g(j + "l")], jp], _next(env, j, "w_p", N_C)),
        }
        assert set(cases) == set(COMP)
        for name, (inputs, expected) in cases.items():
            got = _outputs(COMP[name], inputs)
            for a, b in zip(got, expected, strict=True):
                # the step's intermediates were rounded once to double to feed the component: the
                # difference is that rounding propagated, far below 1e-9 relative for these laws
                assert mpmath.almosteq(a, b, rel_eps=1e-9, abs_eps=1e-18), (name, i, a, b)


@pytest.mark.parametrize("fn", COMPS, ids=lambda f: f.name)
def test_components_are_joint_independent(fn):
    """One generated function serves every joint: the per-joint block is the jparams input port."""
    assert fn.inputs[-1].name == "jparams"
    assert [s.name for s in fn.inputs[-1].signals] == ["T"] + [n for n, _, _ in JOINT_PARAMS]
    for port in (*fn.inputs, *fn.outputs):
        assert not any(s.name.startswith("j1_") for s in port.signals)
