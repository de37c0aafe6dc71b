"""Straight-line linear solve for the IR: an LDLᵀ factorisation of a small symmetric positive-definite
matrix (the mass matrices of the plant), every pivot and factor a named intermediate.

LDLᵀ needs no square root and no pivoting for SPD matrices, so the generated code is branch-free.
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

from mrm_codegen.symbolic.ir import Builder

Expr = sp.Expr


def ldl_solve(b: Builder, A: sp.Matrix, rhs: Sequence[Expr], name: str, equation: str, note: str) -> list[Expr]:
    """x with A x = rhs for SPD A (n×n), as IR assignments named ``{name}_…``."""
    n = A.shape[0]
    L: dict[tuple[int, int], Expr] = {}
    D: list[Expr] = []
    for j in range(n):
        d = A[j, j] - sum((L[j, k] ** 2 * D[k] for k in range(j)), sp.Integer(0))
        D.append(b.let(f"{name}_D{j}", d, equation, f"{note}: LDL pivot {j}"))
        for i in range(j + 1, n):
            lij = (A[i, j] - sum((L[i, k] * L[j, k] * D[k] for k in range(j)), sp.Integer(0))) / D[j]
            L[i, j] = b.let(f"{name}_L{i}{j}", lij, equation, f"{note}: LDL factor")
    y: list[Expr] = []
    for i in range(n):
        y.append(b.let(f"{name}_y{i}", rhs[i] - sum((L[i, k] * y[k] for k in range(i)), sp.Integer(0)),
                       equation, f"{note}: forward substitution"))
    x: list[Expr] = [sp.Integer(0)] * n
    for i in reversed(range(n)):
        xi = y[i] / D[i] - sum((L[k, i] * x[k] for k in range(i + 1, n)), sp.Integer(0))
        x[i] = b.let(f"{name}_x{i}", xi, equation, f"{note}: back substitution")
    return x
