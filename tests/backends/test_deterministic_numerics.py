"""The machine-independent numerics behind the committed reports (docs/reproducibility.md): the exp kernel's NumPy
twin (backends/numpy_exp.py) and the Jacobi eigenvalues (backends/jacobi.py), each against an independent oracle."""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

from mrm_codegen.backends import numpy_exp
from mrm_codegen.backends.exp_bound import KERNEL, SUBNORMAL_MIN, bound_u
from mrm_codegen.backends.jacobi import symmetric_eigenvalues

U = 2.0**-53


def test_exp_twin_meets_the_kernels_proven_bound_against_mpmath():
    """Relative error <= bound_u(double) u (docs/accuracy.md) plus half the smallest subnormal, at random points of
    the whole finite range, near 0 and near the thresholds; mpmath at 120 bits is the reference."""
    rng = np.random.default_rng(20)
    kp = KERNEL["double"]
    x = np.concatenate([rng.uniform(kp.xmin, kp.xmax, 4000), rng.uniform(-1, 1, 2000), rng.normal(0, 1e-8, 200),
                        [0.0, -0.0, 5e-324, -5e-324, kp.xmax, kp.xmin, -708.4, -709.0, -744.0, 1.0, -1.0]])
    y = numpy_exp.exp(x)
    worst = 0.0
    with mpmath.workprec(120):
        for xi, yi in zip(x, y, strict=True):
            ref = mpmath.exp(mpmath.mpf(float(xi)))
            err = abs(mpmath.mpf(float(yi)) - ref)
            allowed = bound_u("double") * U * ref + mpmath.mpf(SUBNORMAL_MIN["double"]) / 2  # 2^-1075: no double
            assert err <= allowed, (xi, yi)
            worst = max(worst, float(err / ref / U))
    assert worst > 0.4  # the comparison is not vacuous: the rounding error shows


def test_exp_twin_special_values():
    kp = KERNEL["double"]
    out = numpy_exp.exp(np.array([np.nan, np.inf, -np.inf, np.nextafter(kp.xmax, np.inf), 1000.0,
                                  np.nextafter(kp.xmin, -np.inf), -1000.0]))
    assert np.isnan(out[0])
    assert list(out[1:]) == [np.inf, 0.0, np.inf, np.inf, 0.0, 0.0]
    assert numpy_exp.exp(0.0) == 1.0 and numpy_exp.exp(np.float64(1.0)).shape == ()


def test_jacobi_eigenvalues_against_lapack_and_mpmath():
    """Against LAPACK's eigvalsh (an independent algorithm): both are backward stable, so they agree within a
    few n ε ‖G‖ (asserted: 32 n ε ‖G‖); against mpmath's eigsy at 50 digits on a graded PSD matrix like the PE
    Gram matrices (eigenvalues from 1 down to 1e-14)."""
    rng = np.random.default_rng(7)
    X = rng.normal(size=(50, 5, 9))
    scale = np.geomspace(1.0, 1e-7, 5)
    G = (X @ X.transpose(0, 2, 1)) * scale[None, :, None] * scale[None, None, :]
    got = symmetric_eigenvalues(G)
    want = np.linalg.eigvalsh(G)
    norm = np.max(np.abs(want), axis=1, keepdims=True)
    assert np.all(np.abs(got - want) <= 32 * 5 * np.finfo(float).eps * norm)
    with mpmath.workdps(50):
        ref = sorted(float(v) for v in mpmath.eigsy(mpmath.matrix(G[0].tolist()), eigvals_only=True))
    assert got[0] == pytest.approx(ref, rel=0, abs=32 * 5 * np.finfo(float).eps * norm[0, 0])
    assert np.all(np.diff(got, axis=1) >= 0)


def test_jacobi_handles_diagonal_zero_and_wrong_shapes():
    D = np.diag([3.0, -1.0, 0.0, 2.0])
    assert list(symmetric_eigenvalues(D)) == [-1.0, 0.0, 2.0, 3.0]
    assert list(symmetric_eigenvalues(np.zeros((2, 3, 3))).ravel()) == [0.0] * 6
    with pytest.raises(ValueError, match="square"):
        symmetric_eigenvalues(np.zeros((2, 3)))
