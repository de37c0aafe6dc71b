"""Right-hand side of the simulated plant (docs/plant.md §1, §2), written with the paper's equation functions.

Link side:  M(q) q̈ + C(q, q̇) q̇ + G(q) + r = τ_J + τ_ext          (spatial arm, :mod:`spatial`: CRBA, RNEA)
Motor side: I_im γ_i q̈_mi + τ_Ji/γ_i + f_ri + h_i + d_ci = τ_i        ((15) with the IDC h_i of (17))

q̈_mi = ω̇_mi/γ_i is the motor acceleration in link units and f_ri the true friction (16). The rotor of joint i
is a body on link i − 1 turning about z_mi (fixed in that link) at ω_mi relative to it; its absolute spin is
s_i = ω_mi + z_mi·ω_{i−1}, and h_i = I_im z_mi·α_{i−1} is (17) (α the absolute angular acceleration of link
i − 1). r is the rotors' reaction on the links: the transpose of (17) plus the gyroscopic moment
I_im s_i (ω_{i−1} × z_mi), both from RNEA with the rotors as extra bodies (:func:`spatial.rnea_rotors`); with it
the unforced, frictionless plant conserves energy (tests; the derivation is docs/plant.md §2).

P0 (quasi-rigid): ω_m = γ q̇; τ_J is algebraic, (15) solved for it, and M + Σ I_im v_i v_iᵀ
(v_i = ∂s_i/∂q̇) is one SPD system in q̈. P1 (elastic two-mass, torque-state form): states q, q̇, ω_m, τ_J
with τ̇_J = (ω_m/γ − q̇)/C(τ_J), plus torsional damping b_J(ω_m/γ − q̇) on both sides (not in the paper).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import sympy as sp

from mrm_codegen.plant import friction, transmission
from mrm_codegen.plant.layout import PlantStructure, plant_param_layout
from mrm_codegen.plant.linalg import ldl_solve
from mrm_codegen.plant.spatial import (
    Rotor,
    SpatialArm,
    SpatialLink,
    crba,
    joint_rotations,
    potential_energy,
    rnea_rotors,
    rotor_coupling,
)
from mrm_codegen.symbolic.ir import Builder, Port, PortBuilder
from mrm_codegen.symbolic.joint_model import motor_side_acceleration

Expr = sp.Expr


@dataclass(frozen=True)
class PlantParams:
    gravity: list[Expr]
    joints: tuple[dict[str, Expr], ...]

    def arm(self) -> SpatialArm:
        """The links as a :class:`SpatialArm` of run-time parameters (plant/layout.py: the link fields)."""
        def link(J: dict[str, Expr]) -> SpatialLink:
            I3 = sp.Matrix([[J["I_xx"], J["I_xy"], J["I_xz"]], [J["I_xy"], J["I_yy"], J["I_yz"]],
                            [J["I_xz"], J["I_yz"], J["I_zz"]]])
            return SpatialLink(sp.Matrix(3, 3, lambda r, c: J[f"rot_{r}{c}"]), [J[f"pos_{k}"] for k in "xyz"],
                               [J[f"axis_{k}"] for k in "xyz"], J["mass"], [J[f"com_{k}"] for k in "xyz"], I3)
        return SpatialArm(tuple(link(J) for J in self.joints), self.gravity)

    def motor_axes(self) -> list[list[Expr]]:
        return [[J[f"zm_{k}"] for k in "xyz"] for J in self.joints]


def param_port(ps: PlantStructure) -> tuple[Port, PlantParams]:
    port, shared, joints = plant_param_layout(ps.n).symbols()
    return port, PlantParams([shared[f"g_{k}"] for k in "xyz"], tuple(joints))


def state_port(ps: PlantStructure, name: str = "x", description: str = "plant state") -> tuple[Port, list[dict]]:
    pb = PortBuilder(name, description)
    per = [{f: pb.add(f"{name}_j{i + 1}_{f}", unit, meaning) for f, unit, meaning in ps.state_fields()}
           for i in range(ps.n)]
    return pb.freeze(), per


def vector_port(name: str, description: str, field: str, unit: str, meaning: str, n: int) -> tuple[Port, list[Expr]]:
    pb = PortBuilder(name, description)
    vals = [pb.add(f"{name}_j{i + 1}_{field}", unit, meaning) for i in range(n)]
    return pb.freeze(), vals


@dataclass(frozen=True)
class Arm:
    """The link side at one state: rotations, M(q) and the rotor couplings κ of (17), named once per tag."""

    arm: SpatialArm
    R: list[sp.Matrix]
    M: sp.Matrix
    kappa: dict[tuple[int, int], Expr]


def arm_at(b: Builder, P: PlantParams, q: Sequence[Expr], tag: str) -> Arm:
    arm = P.arm()
    R = joint_rotations(b, arm, q, tag=f"{tag}kin")
    return Arm(arm, R, crba(b, arm, q, tag=f"{tag}crba", R=R), rotor_coupling(b, arm, P.motor_axes(), R, f"{tag}kap"))


def gravity_torque(b: Builder, P: PlantParams, q: Sequence[Expr], tag: str = "grav") -> list[Expr]:
    """G(q), RNEA at rest."""
    arm = P.arm()
    return rnea_rotors(b, arm, q, None, None, tag, None, joint_rotations(b, arm, q, tag=f"{tag}kin"))[0]


@cache
def _joint_torque_from_15():
    """(15) solved for the transmitted torque: τ_J = γ(τ − f − h − d − I_m γ q̈)."""
    qdd, tau, tJ, f, h, d, Im, gear = sp.symbols("qdd tau tJ f h d Im gear", real=True)
    sol = sp.solve(sp.Eq(qdd, motor_side_acceleration(tau, tJ, f, h, d, Im, gear)), tJ)
    assert len(sol) == 1
    return (qdd, tau, f, h, d, Im, gear), sol[0]


def joint_torque_15(qdd: Expr, tau: Expr, f: Expr, h: Expr, d: Expr, Im: Expr, gear: Expr) -> Expr:
    args, expr = _joint_torque_from_15()
    return expr.xreplace(dict(zip(args, (qdd, tau, f, h, d, Im, gear), strict=True)))


def _idc(b: Builder, A: Arm, Im: Sequence[Expr], axial_acc: Sequence[Expr], qdd: Sequence[Expr],
         tag: str) -> list[Expr]:
    """(17) h_i = I_im z_mi·α_{i−1}: the velocity part from RNEA (z_m·α at q̈ = 0) plus Σ_{k<i} κ_ik q̈_k."""
    return [b.let(f"{tag}h{i}", Im[i] * (axial_acc[i] + sum((A.kappa[i, k] * qdd[k] for k in range(i)),
                                                             sp.Integer(0))), "(17)", "interconnection torque")
            for i in range(len(qdd))]


def _friction(J: dict[str, Expr], v: Expr, theta_m: Expr) -> Expr:
    return friction.true_friction(v, theta_m, J["fb"], J["fc"], J["fs"], J["ftau"], J["f_pos"], J["v_s"])


def _compliance_args(J: dict[str, Expr]) -> tuple[Expr, ...]:
    return (J["gear"], J["c_F"], J["e_F10"], J["c_W"], J["e_W10"])


def rhs(b: Builder, ps: PlantStructure, P: PlantParams, x: Sequence[dict[str, Expr]], u: Sequence[Expr],
        d_c: Sequence[Expr], tau_ext: Sequence[Expr], tag: str) -> tuple[list[dict[str, Expr]], dict[str, list[Expr]]]:
    """ẋ and algebraic outputs (τ_J transmitted, q̈) at one state; intermediates are named ``{tag}…``."""
    n = ps.n
    q = [xi["q"] for xi in x]
    qd = [xi["qd"] for xi in x]
    A = arm_at(b, P, q, tag)
    gear = [J["gear"] for J in P.joints]
    Im = [J["motor_inertia"] for J in P.joints]
    zm = P.motor_axes()
    if ps.level == "P0":
        f = [b.let(f"{tag}f{i}", _friction(P.joints[i], qd[i], gear[i] * q[i]), "(16)",
                   "true friction at the link velocity (rigid gear); ripple phase theta_m = gear q") for i in range(n)]
        # RNEA at q̈ = 0 with ω_m = γ q̇: the bias of the links and rotors; each rotor's own coordinate
        # θ_mi = γ_i q_i adds γ_i T_i to joint i (docs/plant.md §2)
        bias, rot = rnea_rotors(b, A.arm, q, qd, None, f"{tag}bias", [Rotor(Im[i], zm[i], gear[i] * qd[i])
                                                                      for i in range(n)], A.R)
        v = [[gear[i] if k == i else A.kappa.get((i, k), sp.Integer(0)) for k in range(n)] for i in range(n)]
        Amat = sp.zeros(n, n)
        for j in range(n):
            for k in range(j + 1):
                e = A.M[j, k] + sum((Im[i] * v[i][j] * v[i][k] for i in range(j, n)), sp.Integer(0))
                Amat[j, k] = Amat[k, j] = b.let(f"{tag}A{j}_{k}", e, "(15), (17)",
                                                "rigid-gear mass matrix M + sum I_m v v^T (SPD)")
        rv = [b.let(f"{tag}r{j}", gear[j] * (u[j] - f[j] - d_c[j]) + tau_ext[j] - bias[j] - gear[j] * rot[j].torque,
                    "(15), (17)", "generalised force") for j in range(n)]
        qdd = ldl_solve(b, Amat, rv, f"{tag}acc", "(15), (17)", "link acceleration, rigid gear")
        h = _idc(b, A, Im, [r.axial_acc for r in rot], qdd, tag)
        tau_J = [b.let(f"{tag}tauJ{i}", joint_torque_15(qdd[i], u[i], f[i], h[i], d_c[i], Im[i], gear[i]), "(15)",
                       "transmitted joint torque") for i in range(n)]
        xdot = [{"q": qd[i], "qd": qdd[i]} for i in range(n)]
        return xdot, {"tau_J": tau_J, "qdd": qdd}
    # P1: elastic two-mass
    om = [xi["omega_m"] for xi in x]
    tJe = [xi["tau_J"] for xi in x]
    vm = [b.let(f"{tag}v{i}", om[i] / gear[i], "(15)", "motor velocity in link units") for i in range(n)]
    theta_m = [transmission.motor_angle(q[i], tJe[i], *_compliance_args(P.joints[i])) for i in range(n)]
    f = [b.let(f"{tag}f{i}", _friction(P.joints[i], vm[i], theta_m[i]), "(16)", "true friction at the motor velocity")
         for i in range(n)]
    tau_T = [b.let(f"{tag}tauT{i}", tJe[i] + P.joints[i]["b_J"] * (vm[i] - qd[i]), "docs/plant.md §1",
                   "transmitted torque: elastic + torsional damping") for i in range(n)]
    net = [b.let(f"{tag}net{i}", u[i] - tau_T[i] / gear[i] - f[i] - d_c[i], "(15)",
                 "net torque on rotor i, I_m times its absolute acceleration") for i in range(n)]
    # the rotors' axial momentum rate is the net torque on them, so RNEA at q̈ = 0 carries their whole reaction
    bias, rot = rnea_rotors(b, A.arm, q, qd, None, f"{tag}bias", [Rotor(Im[i], zm[i], om[i], torque=net[i])
                                                                  for i in range(n)], A.R)
    force = [b.let(f"{tag}F{j}", tau_T[j] + tau_ext[j] - bias[j], "docs/plant.md §2", "link-side force")
             for j in range(n)]
    qdd = ldl_solve(b, A.M, force, f"{tag}acc", "docs/plant.md §2", "link acceleration")
    h = _idc(b, A, Im, [r.axial_acc for r in rot], qdd, tag)
    qdd_m = [b.let(f"{tag}qddm{i}", motor_side_acceleration(u[i], tau_T[i], f[i], h[i], d_c[i], Im[i], gear[i]),
                   "(15)", "motor acceleration in link units") for i in range(n)]
    C = [transmission.compliance(tJe[i], *_compliance_args(P.joints[i])) for i in range(n)]
    xdot = [{"q": qd[i], "qd": qdd[i], "omega_m": gear[i] * qdd_m[i],
             "tau_J": b.let(f"{tag}dtauJ{i}", (vm[i] - qd[i]) / C[i], "(8), (11)", "torque-state form")}
            for i in range(n)]
    return xdot, {"tau_J": tau_T, "qdd": qdd}


def spring_energy(tau: Expr, J: dict[str, Expr]) -> Expr:
    """W(τ) = ∫_0^τ s C(s) ds, the energy stored in the elastic transmission (P1).

    The generic antiderivative (``conds="none"``): SymPy's case split on c_W, e_W10, gear ≠ 0 would be a
    Piecewise, outside the IR's operators, and the spec requires all three positive."""
    s = sp.Symbol("_s", positive=True)
    c = transmission.compliance(s, *_compliance_args(J))
    t = sp.Symbol("_t", positive=True)
    w = sp.integrate(s * c, (s, 0, t), conds="none")
    return w.subs(t, sp.Abs(tau))


def mechanical_energy(b: Builder, ps: PlantStructure, P: PlantParams, x: Sequence[dict[str, Expr]]) -> Expr:
    """Total energy: link kinetic ½ q̇ᵀM q̇ + rotor kinetic ½ I_m s² (s the absolute spin, module doc) + gravity
    (+ spring, P1)."""
    n = ps.n
    q = [xi["q"] for xi in x]
    qd = [xi["qd"] for xi in x]
    A = arm_at(b, P, q, "E_")
    E = sum((A.M[j, k] * qd[j] * qd[k] for j in range(n) for k in range(n)), sp.Integer(0)) / 2
    E += potential_energy(b, A.arm, q, "E_pot", A.R)
    for i in range(n):
        J = P.joints[i]
        om = J["gear"] * qd[i] if ps.level == "P0" else x[i]["omega_m"]
        s_abs = om + sum((A.kappa[i, k] * qd[k] for k in range(i)), sp.Integer(0))
        E += J["motor_inertia"] * s_abs**2 / 2
        if ps.level == "P1":
            E += spring_energy(x[i]["tau_J"], J)
    return E
