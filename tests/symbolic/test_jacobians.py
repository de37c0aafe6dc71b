"""Derivatives the laws need come from differentiating the source; check them against complex step,
and the float64 evaluation of the whole step against a 50-digit mpmath evaluation of the same IR."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from oracles import mp_evaluate

from mrm_codegen.symbolic import basis
from mrm_codegen.symbolic.controller import build_init
from mrm_codegen.symbolic.evaluate import Evaluator

l = sp.Symbol("l", real=True)
H = 1e-30  # complex-step size: no subtractive cancellation, error O(h²)


@ci_examples(50)
@given(st.sampled_from(["even", "gauss"]), st.floats(-0.5, 0.5), st.floats(0.01, 0.2), st.integers(1, 7))
def test_52_critic_gradient_matches_complex_step(kind, lv, s, n):
    """(52) ∇σ_ic(l) = ∂σ_ic/∂l (A8): differentiated expression vs complex step of the basis itself."""
    sig = basis.critic_basis(l, kind, n, sp.Float(s), sp.Float(2 * s * s))
    grad = basis.gradient(sig, l)
    f = sp.lambdify(l, sig, "numpy")
    g = sp.lambdify(l, grad, "numpy")
    cs = np.imag(np.asarray(f(lv + 1j * H), dtype=complex)) / H
    ref = np.asarray(g(lv), dtype=float)
    # both are float64 evaluations of well-conditioned Gaussians: a few ulps of the largest term; the
    # complex step's imaginary part h f'(l) underflows once |f'| < ~1e-278 (h = 1e-30), hence the floor
    scale = np.max(np.abs(np.asarray(f(lv), dtype=float))) / (s * s)
    assert np.all(np.abs(cs - ref) <= 1e-13 * scale + 1e-270)


@ci_examples(30)
@given(st.lists(st.floats(-2, 2), min_size=3, max_size=5), st.floats(0.3, 3.0))
def test_42_identifier_basis_derivative_matches_complex_step(x, width):
    """σ'_iv = ∂σ_iv/∂x̂_iv (A4) of the Gaussian (34), by differentiation vs complex step."""
    xs = sp.symbols(f"x0:{len(x)}", real=True)
    centre = [0.3 * k - 0.5 for k in range(len(x))]
    e = basis.gaussian_rbf(xs, centre, sp.Float(width))
    d = sp.diff(e, xs[-1])
    f = sp.lambdify(xs, e, "numpy")
    g = sp.lambdify(xs, d, "numpy")
    cs = np.imag(f(*x[:-1], x[-1] + 1j * H)) / H
    assert abs(cs - g(*x)) <= 1e-13 * (1 + abs(g(*x)))


def _random_inputs(rng, st_, p):
    n = st_.n
    meas = np.array([v for j in range(n) for v in (rng.uniform(-0.5, 0.5), 100 * rng.uniform(-0.5, 0.5),
                                                   rng.uniform(-0.3, 0.3))])
    ref = np.array([v for j in range(n) for v in (rng.uniform(-0.5, 0.5), rng.uniform(-0.2, 0.2),
                                                  rng.uniform(-0.02, 0.02))])
    (x0,) = Evaluator(build_init(st_))(meas, ref, p)
    x = x0 + rng.normal(0, 1e-3, x0.shape)  # weights and integrators away from their initial values
    meas2 = meas + np.array([v for j in range(n) for v in (1e-5, 5e-3, 0.01)]) * rng.uniform(-1, 1, meas.shape)
    return x, meas2, ref


def test_step_float64_matches_mpmath(reference_structure, reference_params, reference_step):
    """SymPy-lambdified float64 evaluation of the whole step vs 50-digit mpmath of the same IR.

    Tolerance: relative 1e-10 on every output (absolute floor only at the subnormal range). Each
    output is a short chain of operations; the worst cancellations are the first differences
    (q − q_prev)/T and the Euler increments w + TΔ (relative amplification ≲ 1e3–1e4), the tan of
    (13) adds ≲ c_F τ_clamp π/2 ≈ 4 (hypothesis-B values): ≲ 1e5 ulps ≈ 2e-11. Observed: ≤ 1.1e-12.
    """
    fn = reference_step  # build_step(reference_structure), tests/conftest.py
    ev = Evaluator(fn)
    rng = np.random.default_rng(7)
    for _ in range(3):
        x, meas, ref = _random_inputs(rng, reference_structure, reference_params)
        got = ev(x, meas, ref, reference_params)
        want = mp_evaluate(fn, [x, meas, ref, reference_params])
        for g, w, port in zip(got, want, fn.outputs, strict=True):
            w = np.array([float(v) for v in w])
            bad = np.abs(g - w) > 1e-10 * np.abs(w) + 1e-300
            assert not bad.any(), [port.signals[k].name for k in np.flatnonzero(bad)]


def test_step_casadi_matches_mpmath(reference_structure, reference_params, reference_step,
                                    reference_step_casadi):
    """The derived CasADi representation (automatic translation) agrees with the 50-digit evaluation
    of the SymPy source to the same relative 1e-10 (same operations, same conditioning argument)."""
    fn, cf = reference_step, reference_step_casadi  # build_step(reference_structure) and its to_casadi
    rng = np.random.default_rng(11)
    for _ in range(3):
        x, meas, ref = _random_inputs(rng, reference_structure, reference_params)
        got = [np.asarray(v).ravel() for v in cf(x, meas, ref, reference_params)]
        want = mp_evaluate(fn, [x, meas, ref, reference_params])
        for g, w, port in zip(got, want, fn.outputs, strict=True):
            w = np.array([float(v) for v in w])
            bad = np.abs(g - w) > 1e-10 * np.abs(w) + 1e-300
            assert not bad.any(), [port.signals[k].name for k in np.flatnonzero(bad)]


@pytest.mark.parametrize("kind", ["even", "gauss"])
@pytest.mark.parametrize("n", [1, 2, 4, 5, 6])
def test_critic_basis_is_symmetric_in_l(kind, n):
    """A13: the critic basis as a set is mirror-symmetric in l (even: each neuron is even; gauss: the
    centres are symmetric about 0 for any N_c), so the least-squares fit of an odd ∇J* has ∇Ĵ(0) = 0."""
    s = sp.Rational(1, 20)
    sig = basis.critic_basis(l, kind, n, s, 2 * s * s)
    mirrored = [e.xreplace({l: -l}) for e in sig]
    assert sorted(map(sp.srepr, map(sp.expand, sig))) == sorted(map(sp.srepr, map(sp.expand, mirrored)))
