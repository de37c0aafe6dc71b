"""Eigenvalues of a stack of small symmetric matrices with the same bits on every machine: the cyclic Jacobi method
in NumPy elementwise arithmetic (+ − × ÷ √, each correctly rounded by IEEE 754, in a fixed order).

LAPACK's ``eigvalsh`` is not machine-independent: its blocked kernels come from the BLAS, whose summation order
depends on the CPU and the thread count. Jacobi rotations need no BLAS and are accurate to a few ε‖G‖ in every
eigenvalue (Demmel–Veselić); they converge quadratically, so a fixed number of sweeps suffices for the sizes
used here (the critic's N_c ≤ 10 neurons): :data:`SWEEPS` sweeps leave off-diagonal mass below ε‖G‖ for n ≤ 16.
"""

from __future__ import annotations

import numpy as np

#: cyclic sweeps: the off-diagonal norm falls quadratically after the first few (Jacobi's method)
SWEEPS = 12


def symmetric_eigenvalues(G: np.ndarray) -> np.ndarray:
    """Eigenvalues, ascending, of each symmetric matrix of the stack ``G`` (shape ``(..., n, n)``; only the
    upper triangle is read)."""
    A = np.array(G, dtype=np.float64, copy=True)
    n = A.shape[-1]
    if A.shape[-2] != n:
        raise ValueError(f"expected a stack of square matrices, got shape {A.shape}")
    iu = np.triu_indices(n, 1)
    A[..., iu[1], iu[0]] = A[..., iu[0], iu[1]]  # symmetric from the upper triangle
    for _ in range(SWEEPS):
        for p in range(n - 1):
            for q in range(p + 1, n):
                apq = A[..., p, q]
                app, aqq = A[..., p, p], A[..., q, q]
                nz = apq != 0.0
                with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                    theta = np.where(nz, (aqq - app) / (2.0 * np.where(nz, apq, 1.0)), 0.0)
                    # t = tan of the rotation angle, the smaller root of t² + 2θt − 1 = 0 (|t| ≤ 1)
                    t = np.where(nz, np.where(theta >= 0.0, 1.0, -1.0) / (np.abs(theta) + np.sqrt(theta * theta + 1.0)),
                                 0.0)
                t = np.where(np.isfinite(t), t, 0.0)  # θ² overflowed: the rotation is below rounding
                c = 1.0 / np.sqrt(t * t + 1.0)
                s = t * c
                Ap = A[..., :, p].copy()
                Aq = A[..., :, q].copy()
                A[..., :, p] = c[..., None] * Ap - s[..., None] * Aq
                A[..., :, q] = s[..., None] * Ap + c[..., None] * Aq
                Rp = A[..., p, :].copy()
                Rq = A[..., q, :].copy()
                A[..., p, :] = c[..., None] * Rp - s[..., None] * Rq
                A[..., q, :] = s[..., None] * Rp + c[..., None] * Rq
    return np.sort(np.diagonal(A, axis1=-2, axis2=-1), axis=-1)
