"""The A13 "game" initialisation of the critic weights (symbolic/parameters.py): a least-squares fit computed in
high precision and rounded once, so that its bits do not depend on the machine's BLAS/LAPACK
(docs/reproducibility.md)."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest
import sympy as sp

from mrm_codegen.symbolic import basis
from mrm_codegen.symbolic.parameters import FIT_DPS, FIT_HALF, critic_game_weights

CASES = [("even", 5, 0.05, 0.005, 1.2e-3, 0.2), ("gauss", 5, 0.05, 0.005, 3.0e-3, 0.2),
         ("even", 3, 0.1, 0.02, 0.5, 0.3)]


def _design(kind, n, scale, width, fit_range):
    l = sp.Symbol("l", real=True)
    grads = basis.gradient(basis.critic_basis(l, kind, n, sp.Float(scale), sp.Float(width)), l)
    f = sp.lambdify(l, grads, "numpy")
    grid = fit_range * np.arange(-FIT_HALF, FIT_HALF + 1) / FIT_HALF
    return grid, np.array([np.broadcast_to(np.asarray(g, dtype=float), grid.shape) for g in f(grid)]).T


@pytest.mark.parametrize("case", CASES)
def test_fit_agrees_with_a_float_least_squares_solver(case):
    """LAPACK's float solution of the same problem (an independent solver) differs by about κ ε (κ ≤ 1e3 for these
    bases): rel 1e-11 with an absolute floor of 1e-11 of the largest weight."""
    kind, n, scale, width, P, fit_range = case
    grid, A = _design(kind, n, scale, width, fit_range)
    assert np.linalg.cond(A) < 1e3
    want, *_ = np.linalg.lstsq(A, 2 * P * grid, rcond=None)
    got = critic_game_weights(kind, n, scale, width, P, fit_range)
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-11 * np.max(np.abs(want)))


@pytest.mark.parametrize("case", CASES[:1])
def test_fit_satisfies_the_normal_equations_in_high_precision(case):
    """Aᵀ(A w − b) = 0 at the rounded weights to within what rounding w to doubles leaves: |Aᵀr|_k ≤
    ‖A‖² · (ε/2) · ‖w‖ · n (evaluated in FIT_DPS digits, a check independent of the QR the fit used)."""
    kind, n, scale, width, P, fit_range = case
    w = critic_game_weights(kind, n, scale, width, P, fit_range)
    l = sp.Symbol("l", real=True)
    grads = basis.gradient(basis.critic_basis(l, kind, n, sp.Rational(scale), sp.Rational(width)), l)
    with mpmath.workdps(FIT_DPS):
        f = sp.lambdify(l, grads, "mpmath")
        grid = [mpmath.mpf(fit_range) / FIT_HALF * k for k in range(-FIT_HALF, FIT_HALF + 1)]
        rows = [[mpmath.mpf(g) for g in f(x)] for x in grid]
        r = [mpmath.fsum(a * mpmath.mpf(float(wk)) for a, wk in zip(row, w, strict=True)) - 2 * mpmath.mpf(P) * x
             for row, x in zip(rows, grid, strict=True)]
        At_r = [abs(mpmath.fsum(row[k] * rk for row, rk in zip(rows, r, strict=True))) for k in range(n)]
        norm_A2 = mpmath.fsum(a * a for row in rows for a in row)
        bound = norm_A2 * mpmath.mpf(2) ** -53 * max(abs(float(v)) for v in w) * n
        assert all(v <= bound for v in At_r), (At_r, bound)


def test_fit_is_a_function_of_the_inputs_bits_only():
    """The weights are rounded once from a FIT_DPS-digit solution: computing them again at more digits gives the
    same doubles (the rounding is not near a tie), and a 1-ulp change of P changes them (the fit is not constant)."""
    kind, n, scale, width, P, fit_range = CASES[0]
    w = critic_game_weights(kind, n, scale, width, P, fit_range)
    import mrm_codegen.symbolic.parameters as params

    old = params.FIT_DPS
    try:
        params.FIT_DPS = 2 * old
        assert list(critic_game_weights(kind, n, scale, width, P, fit_range)) == list(w)
    finally:
        params.FIT_DPS = old
    w2 = critic_game_weights(kind, n, scale, width, float(np.nextafter(P, 1.0)), fit_range)
    assert list(w2) != list(w)
