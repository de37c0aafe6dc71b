"""Every interpretation switch value builds a step whose evaluation is finite and changes the law
(no dead switch); E7 and A12 are checked for the specific effect their item describes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import sympy as sp
from tests_paths import SPECS

from mrm_codegen.spec import load_spec
from mrm_codegen.spec.schema import Interpretation
from mrm_codegen.symbolic.controller import build_init, build_step
from mrm_codegen.symbolic.evaluate import Evaluator
from mrm_codegen.symbolic.layout import DIAG, Structure
from mrm_codegen.symbolic.parameters import param_values

BASE = load_spec(SPECS / "reference.toml")


def _variants():
    for f in dataclasses.fields(Interpretation):
        if "choices" in f.metadata:
            for c in f.metadata["choices"]:
                if c != getattr(BASE.interpretation, f.name):
                    yield f.name, c
        elif f.metadata.get("bool"):
            yield f.name, not getattr(BASE.interpretation, f.name)
    yield "friction_sgn_smoothing", 5.0  # wide enough that tanh differs from sgn at this sample


def _spec(name, value):
    return dataclasses.replace(BASE, interpretation=dataclasses.replace(BASE.interpretation, **{name: value}))


def _diag(spec, meas, ref):
    st = Structure.from_spec(spec)
    p = np.array(param_values(spec))
    (x,) = Evaluator(build_init(st))(meas, ref, p)
    x = x + 1e-3  # weights away from zero so every term is active
    u, xn, d = Evaluator(build_step(st))(x, meas, ref, p)
    return u, xn, d


MEAS = np.array([0.01, 100 * 0.0102, 0.05, -0.02, 100 * -0.0199, 0.01])
REF = np.array([0.0, -0.08, 0.001, 0.0, 0.12, -0.002])


@pytest.mark.parametrize(("name", "value"), list(_variants()))
def test_switch_builds_and_evaluates_finite(name, value):
    u, xn, d = _diag(_spec(name, value), MEAS, REF)
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(xn)) and np.all(np.isfinite(d))
    u0, xn0, d0 = _diag(BASE, MEAS, REF)
    # a switch must change something observable (otherwise it is dead)
    assert not (np.array_equal(u, u0) and np.array_equal(xn, xn0) and np.array_equal(d, d0)), name


def test_E7_sign_flips_the_torque_estimate():
    k = [n for n, _, _ in DIAG].index("tau_F_hat")
    _, _, d0 = _diag(BASE, MEAS, REF)
    _, _, d1 = _diag(_spec("torsion_sign", "link_minus_motor"), MEAS, REF)
    for j in range(BASE.n):
        off = j * len(DIAG)
        # (11) is odd in τ_im and tiny (E8); the estimate's sign follows the torsion's
        assert np.sign(d0[off + k]) == -np.sign(d1[off + k]) != 0


def test_A12_actor_outputs_never_enter_71_by_default():
    """A12: with u3_source = critic the u-actor weights do not influence u at all."""
    st = Structure.from_spec(BASE)
    fn = build_step(st)
    w_a = {s for s in fn.input_symbols() if "_w_a_" in s.name}
    # follow dependencies of u through the body
    deps: dict[sp.Symbol, set] = {}
    for a in fn.body:
        free = a.expr.free_symbols
        deps[a.target] = set().union(*[deps.get(s, {s}) for s in free]) if free else set()
    for e in fn.outputs[0].values:
        reach = set().union(*[deps.get(s, {s}) for s in e.free_symbols])
        assert not (reach & w_a)
