"""Link-side rigid-body dynamics of a spatial serial arm of n revolute joints (issue 12, first slice).

Unlike :mod:`rigid_body` (a planar arm derived by Lagrange's equations and simplified with ``trigsimp``), the
arm here has arbitrary joint axes and link frames and is derived by the recursive algorithms of rigid-body
dynamics, written as IR assignments with no simplification:

- the recursive Newton–Euler algorithm (RNEA) for τ = M(q) q̈ + C(q, q̇) q̇ + G(q), so the bias
  C(q, q̇) q̇ + G(q) is RNEA at q̈ = 0 and G(q) RNEA at q̇ = q̈ = 0;
- the composite-rigid-body algorithm (CRBA) for M(q).

Every per-link quantity is named once by :meth:`Builder.let`, so the expressions of link i refer to link i − 1
by symbol and never re-expand it: the build cost is O(n) for RNEA and O(n²) for CRBA (docs/benchmarks.md),
where the Lagrange derivation with ``trigsimp`` grows much faster.

Conventions (the same as Pinocchio's, which the tests use as the independent check): frame i is the frame of
joint i; its pose in frame i − 1 (frame 0 the base) is the joint placement (R_i⁰, p_i) followed by the joint
rotation Rot(a_i, q_i) about the unit axis a_i (in frame i), so R_i = R_i⁰ Rot(a_i, q_i) maps frame-i
coordinates to frame i − 1 and p_i is the origin of frame i in frame i − 1. Link i is rigid in frame i: mass
m_i, centre of mass c_i and rotational inertia I_i about the centre of mass, both in frame i. Gravity g is a
vector in the base frame. Velocities and forces are 3-vectors in the frame of their link (angular ω, linear v of
the frame origin; moment n about the origin, force f).

The rotors (the motor side's inertia, docs/plant.md §2) enter as extra bodies in RNEA (:class:`Rotor`,
:func:`rnea_rotors`) and through the couplings κ of (17) (:func:`rotor_coupling`); :mod:`dynamics` builds the
simulated plant from them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from mrm_codegen.plant.linalg import ldl_solve
from mrm_codegen.symbolic.ir import Builder, Function, Port, PortBuilder

Expr = sp.Expr
Vec = list[Expr]

EQUATION = "docs/plant.md §2"  # the link dynamics M q̈ + C q̇ + G of the plant, here in spatial form


@dataclass(frozen=True)
class SpatialLink:
    """Joint placement (rotation 3×3, translation 3) in the parent frame, joint axis (unit, in the joint's own
    frame) and the link's mass, centre of mass and inertia about the centre of mass (3×3, symmetric), both in
    the joint's frame. Entries are SymPy numbers or symbols (run-time parameters)."""

    rotation: sp.Matrix
    translation: Sequence[Expr]
    axis: Sequence[Expr]
    mass: Expr
    com: Sequence[Expr]
    inertia: sp.Matrix


@dataclass(frozen=True)
class SpatialArm:
    links: tuple[SpatialLink, ...]
    gravity: Sequence[Expr]  # in the base frame, e.g. (0, 0, −9.81) m/s²

    @property
    def n(self) -> int:
        return len(self.links)


def symbolic_arm(n: int) -> SpatialArm:
    """The n-link arm with every quantity a symbol (a run-time parameter): per link 9 rotation, 3 translation,
    3 axis, 1 mass, 3 centre-of-mass and 6 inertia entries, plus the gravity vector."""
    def link(i: int) -> SpatialLink:
        s = sp.symbols(f"R{i}_0:9 p{i}_0:3 a{i}_0:3 m{i} c{i}_0:3 I{i}_0:6", real=True)
        R, p, a, m, c, I6 = s[:9], s[9:12], s[12:15], s[15], s[16:19], s[19:25]
        inertia = sp.Matrix([[I6[0], I6[1], I6[2]], [I6[1], I6[3], I6[4]], [I6[2], I6[4], I6[5]]])
        return SpatialLink(sp.Matrix(3, 3, R), list(p), list(a), m, list(c), inertia)
    return SpatialArm(tuple(link(i) for i in range(n)), list(sp.symbols("g0:3", real=True)))


def _cross(a: Sequence[Expr], b: Sequence[Expr]) -> Vec:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _add(*vs: Sequence[Expr]) -> Vec:
    return [sum((v[k] for v in vs), sp.Integer(0)) for k in range(3)]


def _scale(s: Expr, v: Sequence[Expr]) -> Vec:
    return [s * x for x in v]


def _dot(a: Sequence[Expr], b: Sequence[Expr]) -> Expr:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _mul(R: sp.Matrix, v: Sequence[Expr]) -> Vec:
    return [R[r, 0] * v[0] + R[r, 1] * v[1] + R[r, 2] * v[2] for r in range(3)]


def _mul_t(R: sp.Matrix, v: Sequence[Expr]) -> Vec:
    """Rᵀ v (parent-frame vector into the child frame)."""
    return [R[0, c] * v[0] + R[1, c] * v[1] + R[2, c] * v[2] for c in range(3)]


class _Namer:
    """Names the per-link quantities of one algorithm run ``{tag}_{quantity}{link}``."""

    def __init__(self, b: Builder, tag: str) -> None:
        self.b, self.tag = b, tag

    def vec(self, what: str, i: int, v: Sequence[Expr], note: str) -> Vec:
        return [self.b.let(f"{self.tag}_{what}{i}_{'xyz'[k]}", v[k], EQUATION, f"{note}, link {i + 1}")
                for k in range(3)]

    def mat(self, what: str, i: int, A: sp.Matrix, note: str) -> sp.Matrix:
        return sp.Matrix(3, 3, lambda r, c: self.b.let(f"{self.tag}_{what}{i}_{r}{c}", A[r, c], EQUATION,
                                                       f"{note}, link {i + 1}"))

    def scalar(self, what: str, e: Expr, note: str) -> Expr:
        return self.b.let(f"{self.tag}_{what}", e, EQUATION, note)


def joint_rotations(b: Builder, arm: SpatialArm, q: Sequence[Expr], tag: str = "kin") -> list[sp.Matrix]:
    """R_i = R_i⁰ Rot(a_i, q_i), Rot by Rodrigues' formula cos q I + sin q [a]× + (1 − cos q) a aᵀ."""
    nm = _Namer(b, tag)
    out = []
    for i, (L, qi) in enumerate(zip(arm.links, q, strict=True)):
        c = nm.scalar(f"c{i}", sp.cos(qi), f"cos q, joint {i + 1}")
        s = nm.scalar(f"s{i}", sp.sin(qi), f"sin q, joint {i + 1}")
        a = L.axis
        skew = sp.Matrix([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        rot = c * sp.eye(3) + s * skew + (1 - c) * sp.Matrix(a) * sp.Matrix(a).T
        out.append(nm.mat("R", i, L.rotation * rot, "joint rotation R_i0 Rot(a_i, q_i)"))
    return out


@dataclass(frozen=True)
class Rotor:
    """The rotor of joint i (docs/plant.md §2): axisymmetric, on link i − 1 (the base for i = 1), turning about
    the unit axis z_mi (``axis``, fixed in frame i − 1) at ``omega`` = ω_mi relative to that link. Its absolute
    axial spin is s_i = ω_mi + z_mi·ω_{i−1}; ``torque`` = I_im ṡ_i when it is known (P1: the net torque on the
    rotor, (15)), else I_im (``domega`` + z_mi·α_{i−1}) with α the absolute angular acceleration of link i − 1
    (z_mi·α_{i−1} is the h_i / I_im of (17)). Its transverse inertia and mass belong to link i − 1."""

    inertia: Expr
    axis: Sequence[Expr]
    omega: Expr
    domega: Expr = sp.Integer(0)
    torque: Expr | None = None


@dataclass(frozen=True)
class RotorTerms:
    """Per rotor, from :func:`rnea_rotors`: ``torque`` T = I_m ṡ, ``spin`` s (absolute axial speed) and
    ``axial_acc`` z_m·α of the carrying link (at the q̈ given to RNEA; h_i/I_im of (17) when q̈ is the true one)."""

    torque: Expr
    spin: Expr
    axial_acc: Expr


def rnea(b: Builder, arm: SpatialArm, q: Sequence[Expr], qd: Sequence[Expr] | None, qdd: Sequence[Expr] | None,
         tag: str = "rnea", rotors: Sequence[Rotor] | None = None, R: list[sp.Matrix] | None = None) -> list[Expr]:
    """τ = M(q) q̈ + C(q, q̇) q̇ + G(q) by the recursive Newton–Euler algorithm; ``qd``/``qdd`` None mean zero
    (the bias is ``rnea(q, qd, None)``, gravity ``rnea(q, None, None)``). With ``rotors`` the link torques
    include each rotor's reaction on the link that carries it (:func:`rnea_rotors`)."""
    return rnea_rotors(b, arm, q, qd, qdd, tag, rotors, R)[0]


def rnea_rotors(b: Builder, arm: SpatialArm, q: Sequence[Expr], qd: Sequence[Expr] | None,
                qdd: Sequence[Expr] | None, tag: str = "rnea", rotors: Sequence[Rotor] | None = None,
                R: list[sp.Matrix] | None = None) -> tuple[list[Expr], list[RotorTerms]]:
    """RNEA with rotors: the link torques τ and, per rotor, its :class:`RotorTerms`.

    The rotor of joint i + 1 is one more body on link i. Its angular momentum is H = I_m s z_m (axial: the
    transverse part is in link i's inertia), so the moment link i must supply to it, in frame i, is
    dH/dt = T z_m + I_m s (ω_i × z_m): the axial reaction (whose projections on the joint axes are the transpose
    of (17)) plus the gyroscopic moment a planar arm never feels. It is added to link i's Euler term, so every
    joint inward of the rotor carries it (docs/plant.md §2). The rotor of joint 1 sits on the base: no link
    reaction."""
    n, nm, zero = arm.n, _Namer(b, tag), sp.Integer(0)
    qd = [zero] * n if qd is None else list(qd)
    qdd = [zero] * n if qdd is None else list(qdd)
    R = joint_rotations(b, arm, q) if R is None else R
    terms: list[RotorTerms] = []
    if rotors is not None:  # the rotor of joint 1: the base does not move
        r0 = rotors[0]
        terms.append(RotorTerms(r0.torque if r0.torque is not None else r0.inertia * r0.domega, r0.omega, zero))
    # outward: velocities and accelerations; the base "accelerates" by −g so that gravity needs no other term
    w: Vec = [zero] * 3
    dw: Vec = [zero] * 3
    dv: Vec = [-x for x in arm.gravity]
    forces: list[tuple[Vec, Vec]] = []
    for i, L in enumerate(arm.links):
        p, a = L.translation, L.axis
        dv_o = _add(dv, _cross(dw, p), _cross(w, _cross(w, p)))  # acceleration of the new origin, parent frame
        w_in = nm.vec("wp", i, _mul_t(R[i], w), "parent angular velocity in the link frame")
        dw = nm.vec("dw", i, _add(_mul_t(R[i], dw), _scale(qdd[i], a), _scale(qd[i], _cross(w_in, a))),
                    "angular acceleration")
        w = nm.vec("w", i, _add(w_in, _scale(qd[i], a)), "angular velocity")
        dv = nm.vec("dv", i, _mul_t(R[i], dv_o), "linear acceleration of the joint origin")
        c = L.com
        dv_c = _add(dv, _cross(dw, c), _cross(w, _cross(w, c)))
        F = nm.vec("F", i, _scale(L.mass, dv_c), "Newton: m times the centre-of-mass acceleration")
        N = _add(_mul(L.inertia, dw), _cross(w, _mul(L.inertia, w)))
        if rotors is not None and i + 1 < n:
            r = rotors[i + 1]
            z = r.axis
            s = nm.scalar(f"s{i + 1}", r.omega + _dot(z, w), f"absolute rotor spin, joint {i + 2}")
            za = nm.scalar(f"za{i + 1}", _dot(z, dw), f"z_m . alpha of the carrying link, (17), joint {i + 2}")
            T = r.torque if r.torque is not None else r.inertia * (r.domega + za)
            T = nm.scalar(f"T{i + 1}", T, f"rotor axial momentum rate I_m ds/dt, joint {i + 2}")
            N = _add(N, _scale(T, z), _scale(r.inertia * s, _cross(w, z)))
            terms.append(RotorTerms(T, s, za))
        N = nm.vec("N", i, N, "Euler: I dw + w x I w (+ the rotor it carries)")
        forces.append((F, _add(N, _cross(c, F))))  # moment about the joint origin
    # inward: each link carries its own load plus its child's, expressed in its frame
    tau: list[Expr] = [zero] * n
    f_child: Vec | None = None
    n_child: Vec | None = None
    for i in reversed(range(n)):
        f, m = forces[i]
        if f_child is not None and n_child is not None:
            Rc, pc = R[i + 1], arm.links[i + 1].translation
            f_in = _mul(Rc, f_child)
            f, m = _add(f, f_in), _add(m, _mul(Rc, n_child), _cross(pc, f_in))
        f_child = nm.vec("f", i, f, "force transmitted by the joint")
        n_child = nm.vec("n", i, m, "moment transmitted by the joint, about its origin")
        tau[i] = nm.scalar(f"tau{i}", _dot(arm.links[i].axis, n_child), f"joint torque a^T n, joint {i + 1}")
    return tau, terms


def rotor_coupling(b: Builder, arm: SpatialArm, motor_axes: Sequence[Sequence[Expr]], R: list[sp.Matrix],
                   tag: str = "kap") -> dict[tuple[int, int], Expr]:
    """κ_ik = z_mi · z_lk for k < i, both in frame i − 1: ∂(z_mi·ω_{i−1})/∂q̇_k, the coefficient of q̈_k in (17)
    and of q̇_k in the rotor's absolute spin. The axis of joint k is carried outward frame by frame (O(n²))."""
    nm = _Namer(b, tag)
    kappa: dict[tuple[int, int], Expr] = {}
    in_frame: list[Vec] = []  # axes of joints 1..i + 1 in frame i
    for i in range(arm.n - 1):
        in_frame = [nm.vec(f"z{k}_", i, _mul_t(R[i], z), f"axis of joint {k + 1} in the frame of")
                    for k, z in enumerate(in_frame)] + [list(arm.links[i].axis)]
        for k, z in enumerate(in_frame):
            kappa[i + 1, k] = nm.scalar(f"{i + 1}_{k}", _dot(motor_axes[i + 1], z),
                                        f"z_m{i + 2} . z_l{k + 1}, (17)")
    return kappa


def crba(b: Builder, arm: SpatialArm, q: Sequence[Expr], tag: str = "crba",
         R: list[sp.Matrix] | None = None) -> sp.Matrix:
    """M(q) by the composite-rigid-body algorithm: the composite body of links i…n (mass m, first moment h = m c,
    rotational inertia J about the joint origin) in frame i; M_ij is the moment about a_j of the momentum the
    composite i…n gets from q̇_i = 1, carried inward to joint j ≤ i."""
    n, nm = arm.n, _Namer(b, tag)
    R = joint_rotations(b, arm, q) if R is None else R
    M = sp.zeros(n, n)
    m_c: Expr = sp.Integer(0)
    h_c: Vec = [sp.Integer(0)] * 3
    J_c = sp.zeros(3, 3)
    for i in reversed(range(n)):
        L = arm.links[i]
        c = sp.Matrix(L.com)
        cx = sp.Matrix([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
        J_own = L.inertia - L.mass * cx * cx  # parallel axis: about the joint origin
        if i + 1 < n:  # the child composite, moved from frame i + 1 into frame i
            Rc, p = R[i + 1], arm.links[i + 1].translation
            h_rot = _mul(Rc, h_c)
            px = sp.Matrix([[0, -p[2], p[1]], [p[2], 0, -p[0]], [-p[1], p[0], 0]])
            hx = sp.Matrix([[0, -h_rot[2], h_rot[1]], [h_rot[2], 0, -h_rot[0]], [-h_rot[1], h_rot[0], 0]])
            J_move = Rc * J_c * Rc.T - px * hx - hx * px - m_c * px * px
            m_new = L.mass + m_c
            h_new = _add(_scale(L.mass, L.com), h_rot, _scale(m_c, p))
            J_new = J_own + J_move
        else:
            m_new, h_new, J_new = L.mass, _scale(L.mass, L.com), J_own
        m_c = nm.scalar(f"m{i}", m_new, f"composite mass, links {i + 1}..{n}")
        h_c = nm.vec("h", i, h_new, "composite first moment")
        J_c = nm.mat("J", i, (J_new + J_new.T) / 2, "composite inertia about the joint origin")
        a = L.axis
        f = nm.vec(f"f{i}_", i, _cross(a, h_c), "composite momentum of a unit joint rate")  # m(ω × c) = a × h
        mo = nm.vec(f"n{i}_", i, _mul(J_c, a), "composite angular momentum of a unit joint rate")
        M[i, i] = nm.scalar(f"M{i}_{i}", _dot(a, mo), "mass matrix, diagonal")
        for j in reversed(range(i)):  # carry the momentum inward to joint j
            Rc, p = R[j + 1], arm.links[j + 1].translation
            f_in = _mul(Rc, f)
            mo = nm.vec(f"n{i}_", j, _add(_mul(Rc, mo), _cross(p, f_in)), "momentum moment carried inward")
            f = nm.vec(f"f{i}_", j, f_in, "momentum carried inward")
            M[i, j] = M[j, i] = nm.scalar(f"M{i}_{j}", _dot(arm.links[j].axis, mo), "mass matrix, off-diagonal")
    return M


def potential_energy(b: Builder, arm: SpatialArm, q: Sequence[Expr], tag: str = "pot",
                     R: list[sp.Matrix] | None = None) -> Expr:
    """V = −Σ m_i gᵀ x_ci with x_ci the centre of mass of link i in the base frame (zero at the base origin)."""
    nm = _Namer(b, tag)
    R = joint_rotations(b, arm, q) if R is None else R
    R0 = sp.eye(3)
    x: Vec = [sp.Integer(0)] * 3
    V: Expr = sp.Integer(0)
    for i, L in enumerate(arm.links):
        x = nm.vec("x", i, _add(x, _mul(R0, L.translation)), "joint origin in the base frame")
        R0 = nm.mat("R0", i, R0 * R[i], "link orientation in the base frame")
        V -= L.mass * _dot(arm.gravity, _add(x, _mul(R0, L.com)))
    return nm.scalar("V", V, "potential energy of the links")


def dynamics_function(arm: SpatialArm, parameters: Sequence[Port] = ()) -> Function:
    """One IR Function of the arm: inputs q, q̇, τ (and ``parameters``, ports of the symbols the arm holds);
    outputs M(q) (row-major), the bias C q̇ + G, G, the forward dynamics q̈ = M⁻¹(τ − C q̇ − G) (LDLᵀ) and
    the potential energy V. The tests evaluate it against Pinocchio; it goes through the IR's closed operator
    set like every plant function."""
    n, b = arm.n, Builder()
    for p in parameters:
        b.parameters(p)
    ports = [PortBuilder(name, meaning) for name, meaning in
             (("q", "joint angles"), ("qd", "joint velocities"), ("tau", "joint torques"))]
    q, qd, tau = (pb.add_vector(pb.name, n, unit, pb.description) for pb, unit in
                  zip(ports, ("rad", "rad/s", "Nm"), strict=True))
    M = crba(b, arm, q)
    bias = rnea(b, arm, q, qd, None, tag="bias")
    grav = rnea(b, arm, q, None, None, tag="grav")
    qdd = ldl_solve(b, M, [tau[i] - bias[i] for i in range(n)], "fd", EQUATION, "forward dynamics")
    V = potential_energy(b, arm, q)
    outs = []
    for name, unit, meaning, vals in (("M", "kg*m^2", "mass matrix M(q), row-major", list(M)),
                                      ("bias", "Nm", "C(q, qd) qd + G(q)", bias), ("G", "Nm", "G(q)", grav),
                                      ("qdd", "rad/s^2", "forward dynamics", qdd)):
        ob = PortBuilder(name, meaning)
        ob.add_vector(f"out_{name}", len(vals), unit, meaning, vals)
        outs.append(ob.freeze())
    ob = PortBuilder("V", "potential energy")
    ob.add("out_V", "J", "potential energy of the links", V)
    outs.append(ob.freeze())
    return b.function(f"spatial_arm{n}", "spatial arm dynamics (RNEA, CRBA)", [EQUATION],
                      [pb.freeze() for pb in ports] + list(parameters), outs)
