"""The planar Lagrange derivation the plant used before issue 12, kept as an independent oracle for the tests:
a serial arm of n revolute joints in a vertical plane (docs/plant.md §2).

All joint axes are parallel and horizontal; q_i is the angle of link i relative to link i−1, q_1 from
the horizontal. The model is derived here by Lagrange's equations from the link kinematics, so M, C q̇
and G are never typed in: M = ∂²T/∂q̇², C q̇ from the Christoffel symbols of M, G = ∂V/∂q. For n = 2 it
reduces to the closed form of docs/plant.md §2 (checked by ``tests/plant/test_plant_dynamics.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

Expr = sp.Expr


@dataclass(frozen=True)
class LinkSymbols:
    """Inertial parameters of the links (link side): lengths l_i, masses m_i, centre of mass l_ci from the
    joint, inertia I_i about the centre of mass, and g_perp = g·|z × e_vertical| (gravity in the plane)."""

    length: Sequence[Expr]
    mass: Sequence[Expr]
    com: Sequence[Expr]
    inertia: Sequence[Expr]
    g_perp: Expr


def _absolute_angles(q: Sequence[Expr]) -> list[Expr]:
    return [sum(q[: i + 1], sp.Integer(0)) for i in range(len(q))]


def com_positions(q: Sequence[Expr], links: LinkSymbols) -> list[tuple[Expr, Expr]]:
    """Centre-of-mass position (horizontal, vertical) of every link in the plane of motion."""
    phi = _absolute_angles(q)
    out = []
    for i in range(len(q)):
        x = sum((links.length[j] * sp.cos(phi[j]) for j in range(i)), sp.Integer(0)) + links.com[i] * sp.cos(phi[i])
        y = sum((links.length[j] * sp.sin(phi[j]) for j in range(i)), sp.Integer(0)) + links.com[i] * sp.sin(phi[i])
        out.append((x, y))
    return out


def kinetic_energy(q: Sequence[Expr], qd: Sequence[Expr], links: LinkSymbols) -> Expr:
    """T = Σ ½ m_i |ṗ_ci|² + ½ I_i φ̇_i², φ_i = q_1 + … + q_i (link side only; rotors: :mod:`dynamics`)."""
    phi_d = _absolute_angles(qd)
    T = sp.Integer(0)
    for i, (x, y) in enumerate(com_positions(q, links)):
        xd = sum((sp.diff(x, qj) * qdj for qj, qdj in zip(q, qd, strict=True)), sp.Integer(0))
        yd = sum((sp.diff(y, qj) * qdj for qj, qdj in zip(q, qd, strict=True)), sp.Integer(0))
        T += links.mass[i] * (xd**2 + yd**2) / 2 + links.inertia[i] * phi_d[i] ** 2 / 2
    return T


def potential_energy(q: Sequence[Expr], links: LinkSymbols) -> Expr:
    """V = Σ m_i g_perp y_ci (zero at the horizontal)."""
    return sum((links.mass[i] * links.g_perp * y for i, (_, y) in enumerate(com_positions(q, links))), sp.Integer(0))


def mass_matrix(q: Sequence[Expr], links: LinkSymbols) -> sp.Matrix:
    """M(q) = ∂²T/∂q̇∂q̇ (T is a quadratic form in q̇)."""
    qd = [sp.Dummy(f"qd{i}") for i in range(len(q))]
    T = kinetic_energy(q, qd, links)
    n = len(q)
    return sp.Matrix(n, n, lambda r, c: sp.trigsimp(sp.expand(sp.diff(T, qd[r], qd[c]))))


def coriolis_vector(q: Sequence[Expr], qd: Sequence[Expr], M: sp.Matrix) -> list[Expr]:
    """C(q, q̇) q̇ with Christoffel symbols c_kij = ½(∂M_kj/∂q_i + ∂M_ki/∂q_j − ∂M_ij/∂q_k)."""
    n = len(q)
    out = []
    for k in range(n):
        ck = sp.Integer(0)
        for i in range(n):
            for j in range(n):
                c = (sp.diff(M[k, j], q[i]) + sp.diff(M[k, i], q[j]) - sp.diff(M[i, j], q[k])) / 2
                ck += c * qd[i] * qd[j]
        out.append(sp.factor_terms(sp.expand(ck)))
    return out


def gravity_vector(q: Sequence[Expr], links: LinkSymbols) -> list[Expr]:
    """G(q) = ∂V/∂q."""
    V = potential_energy(q, links)
    return [sp.factor_terms(sp.expand(sp.diff(V, qi))) for qi in q]
