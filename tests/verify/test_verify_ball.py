"""Ball arithmetic: enclosures contain the true values, undecided comparisons are UNKNOWN, never a pass."""

from __future__ import annotations

import casadi as ca
import mpmath
import numpy as np
import pytest
import sympy as sp
from flint import arb

from mrm_codegen.backends.casadi import jacobian_function
from mrm_codegen.verify.ball import (
    Undecided,
    compile_program,
    compile_sympy,
    eval_casadi_tape,
    precision,
    sign_of,
    to_arb,
)
from mrm_codegen.verify.verdict import Verdict, decide_ball

x, y = sp.symbols("x y", real=True)


def test_interval_extension_contains_every_point_value():
    """f over a box contains f at 200 random points of the box (mpmath at 50 digits as the oracle)."""
    f = sp.exp(-(x - sp.Rational(1, 3)) ** 2 / 2) * sp.sin(sp.pi * y) + sp.sqrt(x**2 + 1) / (y**2 + 3) + x**3
    F = compile_sympy(f, [x, y])
    box = (to_arb(0.25).union(to_arb(0.75)), to_arb(-1.0).union(to_arb(0.5)))
    enc = F(*box)
    g = sp.lambdify([x, y], f, "mpmath")
    rng = np.random.default_rng(0)
    mpmath.mp.dps = 50
    for _ in range(200):
        px, py = rng.uniform(0.25, 0.75), rng.uniform(-1.0, 0.5)
        v = g(mpmath.mpf(px), mpmath.mpf(py))
        assert enc.lower() <= arb(str(v)) <= enc.upper()


def test_rationals_and_pi_are_enclosed_not_rounded():
    F = compile_sympy(sp.Rational(1, 3) * 3 - 1 + sp.pi - sp.pi, [])
    v = F()
    assert v.contains(0) and v.rad() < 1e-15
    assert compile_sympy(sp.pi, [])().contains(arb.pi())


def test_program_shares_subexpressions():
    e = sp.exp(x**2)
    prog = compile_program([e, 2 * e, sp.diff(e, x)], [x])
    a, b, c = prog(to_arb(0.5))
    assert (b - 2 * a).contains(0) and c.overlaps(2 * to_arb(0.5) * a)


def test_undecided_comparisons_raise_and_decide_ball_says_unknown():
    straddling = to_arb(-1e-3).union(to_arb(1e-3))
    with pytest.raises(Undecided):
        sign_of(straddling)
    assert sign_of(arb(0)) == 0 and sign_of(to_arb(2.0)) == 1
    a, b = to_arb(1.0).union(to_arb(2.0)), to_arb(1.5)
    assert not (a > b) and not (a <= b)  # flint: both comparisons False for overlapping balls
    for op in (">", ">=", "<", "<="):
        assert decide_ball(a, b, op) is Verdict.UNKNOWN
    assert decide_ball(to_arb(2.0), to_arb(1.0), ">") is Verdict.PROVED
    assert decide_ball(to_arb(1.0), to_arb(1.0), ">") is Verdict.DISPROVED  # equality fails a strict >
    assert decide_ball(to_arb(1.0), to_arb(1.0), ">=") is Verdict.PROVED
    assert decide_ball(arb("nan"), to_arb(1.0), ">") is Verdict.UNKNOWN


def test_piecewise_with_an_undecided_condition_raises():
    F = compile_sympy(sp.Piecewise((x, x > 0), (-x, True)), [x])
    assert F(to_arb(2.0)).contains(2)
    with pytest.raises(Undecided):
        F(to_arb(-1.0).union(to_arb(1.0)))


def test_casadi_tape_in_balls_encloses_casadi_numeric(reference_params, reference_step, reference_step_casadi):
    """The AD Jacobian d state_next / d state of the step, run in ball arithmetic, contains CasADi's float
    evaluation up to float rounding (|float - ball| <= 1e-12 relative to the largest entry)."""
    step, cf = reference_step, reference_step_casadi  # build_step of the shipped structure, its to_casadi
    rng = np.random.default_rng(5)
    ins = [rng.normal(size=p.size) * 0.1 for p in step.inputs[:3]] + [reference_params]
    J = jacobian_function(cf, "state_next", "state").expand()
    with precision(128):
        balls = eval_casadi_tape(J, [[to_arb(float(v)) for v in a] for a in ins])[0]
    num = np.asarray(J.call([ca.DM(a) for a in ins])[0], dtype=float)
    mid = np.array([[float(b.mid()) for b in row] for row in balls])
    rad = np.array([[float(b.rad()) for b in row] for row in balls])
    assert np.max(rad) < 1e-20 * max(1.0, np.max(np.abs(mid)))
    np.testing.assert_allclose(num, mid, rtol=0, atol=1e-12 * np.max(np.abs(mid)))
