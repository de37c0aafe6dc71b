"""Neural-network activation functions: the Gaussian RBF (34) and the critic/actor bases (A13).

Derivatives of these bases (∇σ_ic, σ'_iv) are never written by hand: :func:`gradient` differentiates
the expressions returned here.
"""

from __future__ import annotations

from collections.abc import Sequence

import sympy as sp

Expr = sp.Expr


def squared_distance(x: Sequence[Expr], centre: Sequence[Expr]) -> Expr:
    """‖x − γ_v‖², the argument of (34); may be split over groups of components and summed."""
    return sum(((xi - ci) ** 2 for xi, ci in zip(x, centre, strict=True)), sp.Integer(0))


def gaussian_of_distance(r2: Expr, width: Expr) -> Expr:
    """(34) σ = exp(−r²/β_v) as a function of the squared distance r² = ‖x − γ_v‖²."""
    return sp.exp(-r2 / width)


def gaussian_rbf(x: Sequence[Expr], centre: Sequence[Expr], width: Expr) -> Expr:
    """(34) σ(x) = exp(−‖x − γ_v‖²/β_v) for one hidden neuron."""
    return gaussian_of_distance(squared_distance(x, centre), width)


def critic_centre_multiples(kind: str, n_hidden: int) -> list[sp.Rational]:
    """Centres of the critic basis in units of the spacing s (A13).

    ``even``: c_j ∈ {0, s, 2s, …}; ``gauss``: c_j = (j − (N_c − 1)/2) s, symmetric about 0 for every N_c
    (half-integer multiples when N_c is even; an asymmetric set would tilt Ĵ across l = 0, A13).
    """
    if kind == "even":
        return [sp.Integer(j) for j in range(n_hidden)]
    if kind == "gauss":
        return [sp.Rational(2 * j - (n_hidden - 1), 2) for j in range(n_hidden)]
    raise ValueError(kind)


def critic_basis(l: Expr, kind: str, n_hidden: int, scale: Expr, width: Expr) -> list[Expr]:
    """σ_ic(l_i), "similar to the form of (34)" (Section IV), 5 neurons in the paper.

    A13: ``even`` uses pairs σ_j(l) = exp(−(l − c_j)²/b) + exp(−(l + c_j)²/b), so Ĵ is even in l and
    ∇Ĵ(0) = 0 (no constant bias in û_i3); ``gauss`` is the plain (34) form with centres c_j.
    """
    basis = []
    for m in critic_centre_multiples(kind, n_hidden):
        c = m * scale
        if kind == "even":
            basis.append(gaussian_rbf([l], [c], width) + gaussian_rbf([l], [-c], width))
        else:
            basis.append(gaussian_rbf([l], [c], width))
    return basis


def gradient(exprs: Sequence[Expr], x: sp.Symbol) -> list[Expr]:
    """∂σ/∂x for each neuron, by differentiation of the basis expressions."""
    return [sp.diff(e, x) for e in exprs]
